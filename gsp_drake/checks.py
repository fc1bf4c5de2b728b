"""Checks of numbers the package reads from people (scenario files, sweep specs, drive presets,
Context setters): one place for what counts as a finite number, an integer or a number in a
range, and for the words a refusal uses (``field = value: must be ...``)."""

import math
import numbers
import typing
from collections.abc import Callable

import numpy as np


def is_finite_number(value: object) -> bool:
    """Whether ``value`` is a real, finite number (not a bool)."""
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, numbers.Integral) or math.isfinite(value)


def is_integer(value: object) -> bool:
    """Whether ``value`` is an integer (Python's or numpy's; not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def reads_as_float(value: object) -> bool:
    """What drake's YAML loader reads as a float: numbers, and text such as "1e9" (YAML 1.1
    reads it as text)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if not isinstance(value, str):
        return False
    try:
        float(value)
    except ValueError:
        return False
    return True


def shown(value: object) -> object:
    """``value`` as a message quotes it: a numpy scalar as the Python number it holds."""
    return value.item() if isinstance(value, np.generic) else value


def check_number(field: str, value: object, *, low: float = -math.inf,
                 high: float = math.inf, low_open: bool = False,
                 show: Callable[[object], str] = repr) -> None:
    """ValueError ``"{field} = {value}: must be ..."`` unless ``value`` is a finite number
    (``is_finite_number``) in [``low``, ``high``] (``(low, high]`` when ``low_open``). The
    range is said as "must be > 0", "must be >= 0" (no upper end) or "must be in (0, 10]";
    ``show`` quotes a value that is no finite number (``repr``; ``errors.shorten`` for text a
    user may have written at length)."""
    if not is_finite_number(value):
        raise ValueError(f"{field} = {show(shown(value))}: must be a finite number")
    number = typing.cast(float, value)  # a finite real number, checked above
    if number < low or (low_open and number == low) or number > high:
        if high == math.inf:
            why = f"must be {'>' if low_open else '>='} {low:g}"
        else:
            why = f"must be in {'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"{field} = {shown(value)!r}: {why}")
