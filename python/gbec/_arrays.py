"""Input coercion with messages that name the argument (shared by the thin wrappers)."""

from __future__ import annotations

from typing import Any

import numpy as np


def as_float_array(value: Any, what: str) -> np.ndarray:
    """``np.asarray(value, float)``, or a ValueError naming ``what`` when it is not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be a numeric array ({e})") from None
