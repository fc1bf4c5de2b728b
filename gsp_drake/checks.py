"""Checks of numbers the package reads from people (scenario files, sweep specs, command
lines): one place for what counts as a finite number."""

import numbers

import numpy as np


def is_finite_number(value: object) -> bool:
    """Whether ``value`` is a real, finite number (not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and \
        bool(np.isfinite(value))
