"""Input validation shared by the public entry points."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError


def vector(value: Any, size: int, name: str) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector of ``size`` entries, or raise InputError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {value!r}") from exc
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values: {arr}")
    return arr


def positive(value: Any, size: int, name: str) -> NDArray[np.float64]:
    """A scalar or ``size``-vector of strictly positive finite values, broadcast to ``(size,)``."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    arr = vector(arr, size, name)
    if np.any(arr <= 0):
        raise InputError(f"{name} must be > 0, got {arr}")
    return arr
