"""Input coercion with messages that name the argument (shared by the thin wrappers)."""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from typing import Any

import numpy as np

# numpy casts these to float silently (True -> 1.0, dropping imaginary parts, parsing text).
_REFUSED_KINDS = {"b": "booleans", "c": "complex numbers", "U": "text", "S": "text", "M": "dates", "m": "timedeltas", "V": "records"}

#: Largest C ``int`` the core takes for counts and iteration limits.
INT_MAX = 2**31 - 1


def as_float_array(value: Any, what: str) -> np.ndarray:
    """``np.asarray(value, float)``, or a ValueError naming ``what`` when it is not real numbers."""
    try:
        raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError, OverflowError, RecursionError) as e:
        raise ValueError(f"{what} must be a numeric array ({e})") from None
    kind = _REFUSED_KINDS.get(raw.dtype.kind)
    if kind is not None:
        raise ValueError(f"{what} must be a real numeric array, got {kind} (dtype {raw.dtype})")
    try:
        return np.asarray(raw, dtype=float)
    except OverflowError:  # a Python int beyond a float (1e308)
        raise ValueError(f"{what} holds an integer too large for a floating-point number") from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be a numeric array ({e})") from None


def as_int(value: Any, what: str, lo: int, hi: int = INT_MAX) -> int:
    """An integer in ``[lo, hi]`` (an integral float such as ``10.0`` is accepted), or a
    ValueError naming ``what``."""
    if type(value) is int and lo <= value <= hi:
        return value  # the usual case, before the checks below (bool is not type int)
    if isinstance(value, bool):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    try:
        n = operator.index(value)
    except TypeError:
        if isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
            n = int(value)
        else:
            raise ValueError(f"{what} must be an integer, got {value!r}") from None
    if hi < INT_MAX and not lo <= n <= hi:
        raise ValueError(f"{what} must be >= {lo} and <= {hi}, got {n}")
    if n < lo:
        raise ValueError(f"{what} must be >= {lo}, got {n}")
    if n > hi:
        raise ValueError(f"{what} must be <= {hi} (the core takes a C int), got {n}")
    return n


def as_mapping(value: Any, what: str) -> Mapping:
    """``value`` (``{}`` for None) when it is a mapping, else a TypeError naming ``what``."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{what} must be a mapping of feature name to points, got {type(value).__name__}")
    return value


def as_float(value: Any, what: str) -> float:
    """A real number, or a ValueError naming ``what`` (range checks are the core's). Text,
    booleans and complex numbers are refused rather than parsed or truncated."""
    if type(value) is float:
        return value  # the usual case, before the checks below
    if isinstance(value, (str, bytes, bool, np.bool_, complex, np.complexfloating)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{what} is an integer too large for a floating-point number") from None
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None
