"""One-line refusals of a configuration object's fields when it is built (issue 31):
``Owner.field must be … (got value)``, ``owner`` the class name (``type(self).__name__``).

A number is a real (not a bool); ``finite`` refuses NaN and ±inf, ``positive`` and
``nonnegative`` refuse them too.
"""

from __future__ import annotations

import math
import numbers


def is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def finite(owner: str, name: str, value, error: type[Exception] = ValueError) -> None:
    if not (is_real(value) and math.isfinite(value)):
        raise error(f"{owner}.{name} must be a finite number (got {value!r})")


def positive(owner: str, name: str, value, error: type[Exception] = ValueError) -> None:
    if not (is_real(value) and math.isfinite(value) and value > 0):
        raise error(f"{owner}.{name} must be > 0 (got {value!r})")


def nonnegative(owner: str, name: str, value, error: type[Exception] = ValueError) -> None:
    if not (is_real(value) and math.isfinite(value) and value >= 0):
        raise error(f"{owner}.{name} must be >= 0 (got {value!r})")


def not_nan(owner: str, name: str, value, error: type[Exception] = ValueError) -> None:
    """A real that may be ±inf (an unbounded side), not NaN."""
    if not (is_real(value) and not math.isnan(value)):
        raise error(f"{owner}.{name} must be a number (got {value!r})")


def name(owner: str, field: str, value, error: type[Exception] = ValueError) -> None:
    """A region's name: a non-empty string."""
    if not (isinstance(value, str) and value.strip()):
        raise error(f"{owner}.{field} must be a non-empty region name (got {value!r})")


def integer(owner: str, field: str, value, low: int, error: type[Exception] = ValueError) -> None:
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= low):
        raise error(f"{owner}.{field} must be an integer >= {low} (got {value!r})")
