"""The controller stack's section of a scenario: the controller and the FK estimator's
start, at the loop's period."""

import dataclasses
from typing import Any

from gsp_drake.errors import shorten


@dataclasses.dataclass
class ControllerConfig:
    """A scenario's controller: a shipped name or ``package.module:Class``, and its
    parameters over the defaults (a number, or six for a per-leg parameter)."""

    name: str = ""
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)

    def validate(self) -> "ControllerConfig":
        """ValueError naming the field unless ``name`` is text and ``parameters`` a mapping
        of parameter names (whether the controller exists and takes them is the registry's
        check, ``control.registry.check_controller``).

        Returns:
            This section (checked).
        """
        if not isinstance(self.name, str):
            raise ValueError(f"controller.name = {shorten(self.name)}: must be text (a "
                             "shipped name or package.module:Class)")
        if not isinstance(self.parameters, dict) or \
                not all(isinstance(key, str) for key in self.parameters):
            raise ValueError(f"controller.parameters = {shorten(self.parameters)}: must be a "
                             "mapping of parameter names to values")
        return self


@dataclasses.dataclass
class StackConfig:
    """What the stack is built from: the loop's period (s), the FK estimator's start ("warm":
    the last pose, or "svr": the learned guess) and the controller."""

    time_step: float
    fk_mode: str = "warm"
    controller: ControllerConfig | None = None
