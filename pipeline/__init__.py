"""Ground stages of the Tetrad data reduction and the ``tetrad`` command."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tetrad-reduction")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"
