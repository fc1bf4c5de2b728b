"""Users' controllers that fail, for tests/test_controller_failure.py: each is PD until
t = FAIL_AT, then fails its own way (``tests.failing_controllers:Class`` on the command line)."""

import numpy as np

from gsp_drake.control.base import LegController, PeriodicLegController

FAIL_AT = 0.02  # s: status 20 at the shipped scenarios' 1 ms step


def _pd(e1, e2):
    return -500.0 * e1 - 10.0 * e2


class _Failing(LegController):
    uses_model = False
    fail_at = FAIL_AT

    def forces(self, context, e1, e2):
        f = _pd(e1, e2)
        return f if context.get_time() < self.fail_at - 1e-9 else self.fail(f)

    def fail(self, f):
        raise NotImplementedError


class Raises(_Failing):
    def fail(self, f):
        raise ValueError("boom")


class RaisesLate(Raises):
    """Raises from status 70: after the 50 steps a controller program warms up on."""

    fail_at = 0.07


class ThreeForces(_Failing):
    def fail(self, f):
        return f[:3]


class NonFinite(_Failing):
    def fail(self, f):
        f = f.copy()
        f[2] = np.nan
        f[4] = np.inf
        return f


class ReturnsNone(_Failing):
    def fail(self, f):
        return None


class Text(_Failing):
    def fail(self, f):
        return ["a", "b", "c", "d", "e", "f"]


class Column(_Failing):
    def fail(self, f):
        return f.reshape(6, 1)


class ListOfSix(_Failing):
    """Six finite numbers as a list of ints and floats: accepted (six finite numbers)."""

    def fail(self, f):
        return [int(round(v)) for v in f[:3]] + [float(v) for v in f[3:]]


class BrokenInit(LegController):
    uses_model = False

    def __init__(self):
        super().__init__()
        raise RuntimeError("no gains")

    def forces(self, context, e1, e2):
        return np.zeros(6)


class BrokenUpdate(PeriodicLegController):
    """An integral that breaks in its periodic update at t = FAIL_AT."""

    uses_model = False

    def __init__(self):
        super().__init__()
        self._declare_periodic_state(np.zeros(6), None)

    def _initialize(self, context, discrete_state):
        discrete_state.set_value(np.zeros(6))

    def _update(self, context, discrete_state):
        if context.get_time() >= FAIL_AT - 1e-9:
            raise ZeroDivisionError("division by zero")
        e1, _ = self.next_errors(context, self.period)
        discrete_state.set_value(context.get_discrete_state_vector().value() + e1)

    def forces(self, context, e1, e2):
        return _pd(e1, e2)


class Pd(_Failing):
    """Never fails on its own: PD throughout."""

    def fail(self, f):
        return f
