"""A CasADi function called as compiled C through ctypes: a few microseconds a call, where
a call of the :class:`casadi.Function` from Python costs tens (its argument conversions).

The code is CasADi's, compiled once into the cache of :mod:`auvdp_cli.cache`; its
arguments and results are arrays made once and passed by address. Without a working C
compiler the function runs as CasADi evaluates it, with the same interface.
"""

from __future__ import annotations

import ctypes
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli import cache


class CompiledFunction:
    """``function`` (dense vector inputs and outputs) as C: ``f(*args)`` returns its outputs
    as flat arrays, which the next call overwrites (copy what is kept).

    Parameters
    ----------
    function : casadi.Function
        An SX function; each input and output a dense column or a scalar.
    prefix : str
        The compiled library's name in the cache (:func:`auvdp_cli.cache.library`).
    """

    def __init__(self, function: ca.Function, prefix: str) -> None:
        self.function = function
        sizes_in = [function.numel_in(i) for i in range(function.n_in())]
        sizes_out = [function.numel_out(i) for i in range(function.n_out())]
        self._inputs = [np.zeros(n) for n in sizes_in]
        self._outputs = [np.zeros(n) for n in sizes_out]
        path, self.problem = cache.library(cache.source_of([function]), prefix)
        self._call: Any = None  # the C function (a ctypes one)
        if path is None:
            return
        self._library = ctypes.CDLL(str(path))  # kept open: its function is called
        name = function.name()
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._library, f"{name}_work")(*map(ctypes.byref, sizes))
        n_arg, n_res, n_iw, n_w = (max(s.value, 1) for s in sizes)
        pointers = ctypes.POINTER(ctypes.c_double)
        self._arg = (pointers * n_arg)(*(a.ctypes.data_as(pointers) for a in self._inputs))
        self._res = (pointers * n_res)(*(r.ctypes.data_as(pointers) for r in self._outputs))
        self._iw = (ctypes.c_longlong * n_iw)()
        self._w = (ctypes.c_double * n_w)()
        call = getattr(self._library, name)
        call.restype = ctypes.c_int
        call.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        self._call = call
        self._addresses = tuple(ctypes.addressof(b) for b in (self._arg, self._res, self._iw))
        self._work = ctypes.addressof(self._w)

    @property
    def compiled(self) -> bool:
        """Whether the calls run the compiled code (else CasADi's evaluation)."""
        return self._call is not None

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs at ``args`` (each of its input's size)."""
        if self._call is None:
            return [np.asarray(r, dtype=float).ravel() for r in _listed(self.function(*args))]
        for buffer, value in zip(self._inputs, args, strict=True):
            buffer[:] = value
        if self._call(*self._addresses, self._work, 0):
            raise RuntimeError(f"the compiled {self.function.name()} failed")
        return self._outputs


def _listed(out: object) -> list[object]:
    return list(out) if isinstance(out, (list, tuple)) else [out]
