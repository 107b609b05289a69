"""Transcendental functions whose results do not depend on the loops NumPy chose for the
CPU.

NumPy chooses its loops for ``arctan2``, ``log``, ``exp`` and other transcendental
functions by the CPU's instruction set when it is imported: on an x86 machine with AVX-512
it uses other implementations than on one without, and the results differ in the last bit
(``sin``, ``cos``, ``sqrt`` and ``hypot`` do not). The pose difference feeds such results
into thresholds, roundings to pixel columns and later estimates: on the built-in map, with
NumPy's AVX-512 loops turned off (``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL
AVX512_SPR"``), 268 of 3,362 capture pairs' directions and 8 distances came out different.
These wrappers round the result to :data:`DECIMALS` decimals (multiply, round half to even,
divide: correctly rounded IEEE operations, the same on every CPU), far above any last bit
and far below any threshold, so that two machines agree unless a value falls within a last
bit of a rounding boundary (about one value in a million). (The other CPU-dependent part was
NumPy's ``argpartition``, which keeps different ones of equal values on different CPUs:
:mod:`core.views.columns` sorts stably.) The BLAS kernel is the third: OpenBLAS picks one by
the CPU too, and its matrix products and norms sum in other orders, with or without fused
multiply-adds; the estimator takes its cosines and norms elementwise and makes its one
matrix product exact (:data:`core.views.columns.PROFILE_QUANTUM`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DECIMALS", "arctan2", "log"]

DECIMALS = 9
"""Decimals kept: 1e-9 rad, or 1e-9 in a log ratio."""


def arctan2(y: np.ndarray | float, x: np.ndarray | float) -> np.ndarray | float:
    """``np.arctan2(y, x)`` (radians) rounded to :data:`DECIMALS` decimals; a float for
    scalar inputs."""
    return _rounded(np.arctan2(y, x))


def log(x: np.ndarray | float) -> np.ndarray | float:
    """``np.log(x)`` rounded to :data:`DECIMALS` decimals (float64 inputs; float32 ones
    keep their dtype); a float for scalar inputs."""
    return _rounded(np.log(x))


def _rounded(out: np.ndarray) -> np.ndarray | float:
    """``out`` rounded to :data:`DECIMALS` decimals; a float when it is a scalar."""
    rounded = np.round(out, DECIMALS)
    return float(rounded) if np.ndim(rounded) == 0 else rounded
