"""Argument checks shared by every public constructor: clear ValueErrors, never NaN."""

from __future__ import annotations

import functools
import inspect
import math
import numbers
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def _not_a_real(value: object) -> bool:
    """True for values ``float()`` would accept but that are not real numbers the user meant:
    booleans, complex numbers (numpy's lose the imaginary part with only a warning), text."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return True
    if isinstance(value, numbers.Complex) and not isinstance(value, numbers.Real):
        return True
    return isinstance(value, np.ndarray) and (value.dtype.kind in "bcSUO")


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ValueError if it is not a finite real number.

    Booleans, complex numbers and strings are refused even where ``float()`` would take them.
    """
    if _not_a_real(value):
        raise ValueError(f"{name} must be a finite real number, got {value!r} ({type(value).__name__})")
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


def require_int(name: str, value: int, low: int | None = None) -> int:
    """Return ``value`` as int, or raise ValueError unless it is a whole number ``>= low``.

    Integral floats (``3.0``) are accepted; booleans, NaN, inf, fractions and text are not.
    """
    bound = f" >= {low}" if low is not None else ""
    if _not_a_real(value) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be an integer{bound}, got {value!r}")
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        f = float(value)
        if not math.isfinite(f) or f != math.floor(f):
            raise ValueError(f"{name} must be an integer{bound}, got {value!r}")
        v = int(f)
    if low is not None and v < low:
        raise ValueError(f"{name} must be an integer{bound}, got {value!r}")
    return v


def require_choice(name: str, value: object, choices: Iterable[object]) -> object:
    """Return ``value`` unless it is not one of ``choices`` (then ValueError listing them)."""
    allowed = list(choices)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def checked_keywords(label: str) -> Callable[[F], F]:
    """Decorator: an unknown keyword argument raises ValueError naming it and the allowed set
    (Python itself raises TypeError), before the function runs. ``label`` names the caller."""

    def decorate(func: F) -> F:
        params = inspect.signature(func).parameters
        allowed = sorted(n for n, p in params.items()
                         if n not in ("self", "cls") and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            unknown = sorted(set(kwargs) - set(allowed))
            if unknown:
                raise ValueError(f"{label} got unknown argument(s) {unknown}; allowed: {allowed}")
            return func(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate
