"""Input validation shared by the public entry points."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError


def real_array(value: Any, name: str, show: Callable[[Any], str] = repr) -> NDArray[np.float64]:
    """``value`` as a float array of any shape, or InputError naming ``name`` (``show``: how the
    message gives the value, called only then: an array's repr costs tens of microseconds):
    not numbers, booleans and complex values are refused (NumPy would take booleans as 0/1
    and drop an imaginary part with a warning)."""
    try:
        raw = np.asarray(value)
        real = raw.dtype.kind not in "cb"
        arr = raw.astype(float, copy=False) if real else raw
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {show(value)}") from exc
    if not real:
        kind = "booleans" if raw.dtype.kind == "b" else "complex values"
        raise InputError(f"{name} must be real numbers, got {kind} {show(value)}")
    return arr


def vector(value: Any, size: int, name: str, finite: bool = True) -> NDArray[np.float64]:
    """Return ``value`` as a float vector of ``size`` entries (finite unless ``finite`` is
    False), or raise InputError."""
    arr = real_array(value, name)
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {arr.shape}")
    if finite and not all_finite(arr):
        raise InputError(f"{name} contains NaN or infinite values: {arr}")
    return arr


def all_finite(arr: NDArray[np.float64]) -> bool:
    """Whether every value of a small float array is finite (in plain floats: a quarter of
    the cost of ``np.isfinite(arr).all()`` on a tick's vectors)."""
    return all(map(math.isfinite, arr.ravel().tolist()))


def scalar(value: Any, name: str, minimum: float | None = None, strict: bool = False) -> float:
    """``value`` as a finite float (optionally >= or > ``minimum``), or raise InputError."""
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(out):
        raise InputError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (out <= minimum if strict else out < minimum):
        raise InputError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return out


def time_stamp(t: Any, previous: float | None) -> float:
    """A finite time [s] strictly after ``previous`` (None: the first sample), or InputError."""
    out = scalar(t, "time stamp t [s]")
    if previous is not None and out <= previous:
        raise InputError(f"time stamps must increase strictly: {out} after {previous}")
    return out


def positive(value: Any, size: int, name: str) -> NDArray[np.float64]:
    """A scalar or ``size``-vector of strictly positive finite values, broadcast to ``(size,)``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    arr = vector(arr, size, name)
    if np.any(arr <= 0):
        raise InputError(f"{name} must be > 0, got {arr}")
    return arr
