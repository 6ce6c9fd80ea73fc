"""numba kernels compiled on first use, so importing their module does not import numba.

Importing numba costs 0.3-0.5 s of CPU; a stage that imports a module for its constants
or numpy functions, or runs a path that calls no kernel, should not pay it.  A module
whose kernels are only called through it (from Python, from its own kernels, or from
other modules' ``@njit`` code as ``module.kernel`` or ``from module import kernel``)
declares them with :class:`LazyKernels`::

    _LAZY = LazyKernels(globals())
    njit = _LAZY.njit                  # stands in for numba.njit

    @njit(cache=True)
    def radii_m(lat_rad): ...

    _LAZY.seal()                       # after the last kernel
    compile_kernels = _LAZY.compile    # what `tetrad warmup` calls
    __getattr__ = _LAZY.getattr        # PEP 562: a kernel's name gives its dispatcher

:meth:`LazyKernels.seal` takes the kernels' plain functions out of the module's namespace,
so their names resolve through the module's ``__getattr__``: the first time one is asked
for, every kernel of the module is njit-compiled (numba's own lazy compilation and on-disk
cache, ``cache=True``, as a decorator at import would make them) and the dispatchers are
bound under their names, where the kernels that call one another find them when numba
types them.  Inside the module, Python code calls a kernel as ``_LAZY.kernel("name")``.
"""

from __future__ import annotations

from typing import Callable


class LazyKernels:
    """The numba kernels of one module, compiled the first time one is used.

    Parameters
    ----------
    namespace : the module's ``globals()``.
    aliases : other names of kernels (alias -> kernel name), bound to the same dispatchers.
    """

    def __init__(self, namespace: dict, aliases: dict[str, str] | None = None):
        self.namespace = namespace
        self.aliases = dict(aliases or {})
        self.plain: dict[str, Callable] = {}
        self.options: dict[str, dict] = {}
        self.compiled = False

    def njit(self, **options) -> Callable[[Callable], Callable]:
        """Decorator standing in for ``numba.njit(**options)``: registers the function."""
        def register(fn: Callable) -> Callable:
            self.plain[fn.__name__] = fn
            self.options[fn.__name__] = options
            return fn
        return register

    def seal(self) -> None:
        """Take the registered functions out of the namespace (their names now resolve
        through :meth:`getattr`, to the dispatchers)."""
        for name, fn in self.plain.items():
            if self.namespace.get(name) is fn:
                del self.namespace[name]

    def compile(self) -> None:
        """njit every kernel and bind the dispatchers (and aliases) in the namespace."""
        if self.compiled:
            return
        from numba import njit

        for name, fn in self.plain.items():
            self.namespace.setdefault(name, njit(**self.options[name])(fn))
        for alias, name in self.aliases.items():
            self.namespace.setdefault(alias, self.namespace[name])
        self.compiled = True

    def kernel(self, name: str):
        """The dispatcher of kernel ``name`` (compiling the module's kernels on first use)."""
        self.compile()
        return self.namespace[name]

    def getattr(self, name: str):
        """The module's ``__getattr__``: a kernel's (or alias's) dispatcher."""
        if name in self.plain or name in self.aliases:
            return self.kernel(name)
        raise AttributeError(f"module {self.namespace.get('__name__')!r} has no attribute {name!r}")

    def dir(self) -> list[str]:
        """The module's ``__dir__``: its names and the kernels'."""
        return sorted(set(self.namespace) | set(self.plain) | set(self.aliases))
