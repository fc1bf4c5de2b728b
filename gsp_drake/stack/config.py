"""The controller stack's section of a scenario: the controller and the FK estimator's
start, at the loop's period."""

import dataclasses


@dataclasses.dataclass
class ControllerConfig:
    """A scenario's controller: a shipped name or ``package.module:Class``, and its
    parameters over the defaults (a number, or six for a per-leg parameter)."""

    name: str = ""
    parameters: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class StackConfig:
    """What the stack is built from: the loop's period (s), the FK estimator's start ("warm":
    the last pose, or "svr": the learned guess) and the controller."""

    time_step: float
    fk_mode: str = "warm"
    controller: ControllerConfig | None = None
