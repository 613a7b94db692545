"""A CasADi Function called from Python at the price of a C call.

A CasADi ``Function`` called from Python costs tens of microseconds in argument conversion
(numpy to DM and back), far more than its arithmetic. A closed loop calls the plant and the
PD law once a sample, so they go through the function's generated C code instead, compiled
once into the compiled-code cache (:mod:`auvdp_cli.cache`) and called by ctypes on buffers
allocated here: the same operations in the same order, so the same numbers, bit for bit.
Without a C compiler the CasADi Function itself is called.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import casadi as ca
import numpy as np

from auvdp_cli import cache

_vp = ctypes.c_void_p
#: Compiler flags beyond the cache's: ``-O0`` compiles a plant in a third of the time of
#: ``-O2``, and its call costs about the same from Python.
FLAGS = ("-O0",)


class Native:
    """``function(*inputs) -> output`` of a Function of dense inputs and one dense output.

    Parameters
    ----------
    function : casadi.Function
        An SX Function (or one that expands to it) whose inputs and output are dense.

    Attributes
    ----------
    compiled : bool
        Whether calls go through the compiled C code (False: no compiler, or it failed).
    """

    def __init__(self, function: ca.Function, flags: tuple[str, ...] = FLAGS) -> None:
        self.function = function
        self._sizes = [function.numel_in(i) for i in range(function.n_in())]
        self._inputs = [np.zeros(n) for n in self._sizes]
        self._output = np.zeros(function.numel_out(0))
        self._call: Callable[[], int] | None = None
        self._library = _library(function, flags)
        self.compiled = self._library is not None
        if self._library is not None:
            self._call = self._bind(function.name())

    def _bind(self, name: str) -> Callable[[], int]:
        """The C function with its arguments fixed: the buffers' addresses and the work."""
        assert self._library is not None
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._library, f"{name}_work")(*map(ctypes.byref, sizes))
        self._iw = np.zeros(max(1, sizes[2].value), dtype=np.int64)
        self._w = np.zeros(max(1, sizes[3].value))
        # CasADi's convention: sz_arg and sz_res slots, the calls inside it use those
        # beyond the function's own inputs and outputs (a mapaccum's calls do)
        n_arg, n_res = max(len(self._inputs), sizes[0].value), max(1, sizes[1].value)
        self._arg = (_vp * n_arg)(*[a.ctypes.data for a in self._inputs])
        self._res = (_vp * n_res)(self._output.ctypes.data)
        call = getattr(self._library, name)
        call.argtypes = [_vp, _vp, _vp, _vp, ctypes.c_int]
        args = (
            ctypes.cast(self._arg, _vp),
            ctypes.cast(self._res, _vp),
            self._iw.ctypes.data,
            self._w.ctypes.data,
            0,
        )
        return lambda: call(*args)

    def __call__(self, *inputs: np.ndarray | float) -> np.ndarray:
        """The output, a new array of shape (numel_out,)."""
        if self._call is None:
            return np.asarray(self.function(*inputs), dtype=float).ravel()
        for buffer, value in zip(self._inputs, inputs, strict=True):
            buffer[:] = value
        if self._call() != 0:
            raise RuntimeError(f"{self.function.name()}: the compiled call failed")
        return self._output.copy()


_libraries: dict[tuple[int, tuple[str, ...]], tuple[ca.Function, ctypes.CDLL | None]] = {}


def _library(function: ca.Function, flags: tuple[str, ...]) -> ctypes.CDLL | None:
    """The function's compiled library, looked up once per Function object in a process
    (generating its source costs milliseconds), None without a compiler."""
    key = (id(function), flags)
    if key not in _libraries:  # the Function is kept with it, so that its id stays its own
        path, _ = cache.compiled([function], "auvdp-native", "auvdp_native", flags)
        _libraries[key] = (function, None if path is None else ctypes.CDLL(str(path)))
    return _libraries[key][1]
