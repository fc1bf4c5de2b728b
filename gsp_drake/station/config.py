"""The station's section of a scenario: what ``add_station`` builds from (its step, faults,
disturbance and drives) and the plant's mismatch from the nominal model, set in a Context."""

import dataclasses

from gsp_drake.checks import check_number
from gsp_drake.station.disturbance_config import DisturbanceConfig
from gsp_drake.station.drives.config import DriveConfig
from gsp_drake.station.faults_config import FaultsConfig

MAX_MASS_SCALE = 10.0  # the largest mass mismatch a run may have


@dataclasses.dataclass
class UncertaintyConfig:
    """How the simulated plant differs from the controllers' nominal model: every body's
    mass and rotational inertia (platform and leg sections) is ``mass_scale`` times nominal."""

    mass_scale: float = 1.2

    def validate(self) -> "UncertaintyConfig":
        """ValueError naming the field unless ``mass_scale`` is in (0, ``MAX_MASS_SCALE``].

        Returns:
            This section (checked).
        """
        check_number("uncertainty.mass_scale", self.mass_scale, low=0.0, high=MAX_MASS_SCALE,
                     low_open=True)
        return self


@dataclasses.dataclass
class StationConfig:
    """What the station is built from: the plant's step (s), the faults, the external
    disturbance, the legs' drives and the plant's mass mismatch. A scenario hands its own
    objects (``ScenarioConfig.station_config()``), so an override of one is seen by both."""

    time_step: float
    faults: FaultsConfig = dataclasses.field(default_factory=FaultsConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    drives: DriveConfig = dataclasses.field(default_factory=DriveConfig)
    uncertainty: UncertaintyConfig = dataclasses.field(default_factory=UncertaintyConfig)
