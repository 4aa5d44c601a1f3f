"""Argument checks shared by every public constructor: clear ValueErrors, never NaN."""

from __future__ import annotations

import math
from collections.abc import Iterable


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ValueError if it is not a finite real number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return v


def require_positive(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float, or raise ValueError unless it is finite and > 0."""
    v = require_finite(name, value)
    if v <= 0:
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name} must be > 0{suffix} (finite), got {value!r}")
    return v


def require_in_range(name: str, value: float, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as float, or raise ValueError unless ``low <= value <= high``."""
    v = require_finite(name, value)
    if not low <= v <= high:
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name} must be in [{low}, {high}]{suffix}, got {value!r}")
    return v


def require_choice(name: str, value: object, choices: Iterable[object]) -> object:
    """Return ``value`` unless it is not one of ``choices`` (then ValueError listing them)."""
    allowed = list(choices)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value
