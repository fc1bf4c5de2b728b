"""The one list of the shipped controllers: name -> factory, label and colour, used by the
CLI, the study, the plots and the tests."""

import dataclasses

from gsp_drake.control.adaptive_pid import AdaptivePidController, AdaptivePidParameters
from gsp_drake.control.base import ControllerParameters, LegController
from gsp_drake.control.finite_time_smc import FiniteTimeSmcController, FiniteTimeSmcParameters
from gsp_drake.control.linear_smc import LinearSmcController, LinearSmcParameters
from gsp_drake.control.pd import PdController, PdParameters


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    name: str
    label: str  # as in the paper's tables
    color: str  # matplotlib colour of its curves
    parameters_type: type[ControllerParameters]
    build: type[LegController]  # called with the parameters
    defaults: dict = dataclasses.field(default_factory=dict)  # fixed settings of this entry

    def default_parameters(self):
        return self.parameters_type(**self.defaults)

    def make(self, **parameters):
        """A new controller; ``parameters`` override the defaults (ValueError if unknown)."""
        known = [f.name for f in dataclasses.fields(self.parameters_type)]
        unknown = sorted(set(parameters) - set(known))
        if unknown:
            raise ValueError(f"controller {self.name!r} has no parameter {unknown[0]!r}: its "
                             f"parameters are {known}")
        return self.build(self.parameters_type(**{**self.defaults, **parameters}))

    @property
    def uses_model(self):
        return self.build.uses_model

CONTROLLERS = {entry.name: entry for entry in (
    ControllerEntry("pd", "PD", "tab:blue", PdParameters, PdController),
    ControllerEntry("adaptive_pid", "APID", "tab:green", AdaptivePidParameters,
                    AdaptivePidController),
    ControllerEntry("linear_smc", "LSM", "tab:red", LinearSmcParameters, LinearSmcController),
    ControllerEntry("finite_time_smc", "Prop SM", "tab:purple", FiniteTimeSmcParameters,
                    FiniteTimeSmcController),
    ControllerEntry("finite_time_smc_sat", "PropSat", "tab:orange", FiniteTimeSmcParameters,
                    FiniteTimeSmcController, {"switching": "saturation"}),
)}


def controller_names():
    """The shipped controllers' names, in the paper's order."""
    return list(CONTROLLERS)


def controller_entry(name):
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: choose one of {controller_names()}")
    return CONTROLLERS[name]


def make_controller(name, **parameters):
    """The shipped controller ``name`` with its defaults, or the given ``parameters``."""
    return controller_entry(name).make(**parameters)
