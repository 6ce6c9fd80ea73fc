"""The bottom floor of tetrad: what both the airborne and the ground side stand on.

- :mod:`tetradcore.units`: units, count weights and the airborne computers' rates;
- :mod:`tetradcore.earth`: the one WGS-84 Earth model (numba scalars, vectorised);
- :mod:`tetradcore.assembly`: the Tetrad sensor assembly (axes and calibration,
  compensation, parity and voting): what CPU1 does in flight and the ground re-does;
- :mod:`tetradcore.errors`: :class:`~tetradcore.errors.TetradError` and the exit codes;
- :mod:`tetradcore.io`: atomic parquet / JSON / figure writes with provenance.

This package imports no other package of the project.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tetrad-reduction")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"
