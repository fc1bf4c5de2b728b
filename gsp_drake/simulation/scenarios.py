"""Scenario configs (the paper's Cases 1-3, Sec. 4) as typed dataclasses loaded from YAML with
``pydrake.common.yaml.yaml_load_typed``. The shipped files live in
gsp_drake/simulation/scenarios/."""

import copy
import dataclasses
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from gsp_drake import files
from gsp_drake.checks import check_number, is_integer, reads_as_float
from gsp_drake.errors import one_line, shorten
from gsp_drake.kinematics.trajectories import PoseTrajectory, TrajectoryConfig
from gsp_drake.resources import scenario_dir
from gsp_drake.stack.config import ControllerConfig, StackConfig
from gsp_drake.stack.desired_trajectory import DesiredSamples
from gsp_drake.station.config import StationConfig, UncertaintyConfig
from gsp_drake.station.disturbance_config import DisturbanceConfig, check_disturbance
from gsp_drake.station.drives.config import DriveConfig
from gsp_drake.station.faults_config import FaultsConfig

if typing.TYPE_CHECKING:
    from gsp_drake.geometry import GspGeometry


_Section = typing.TypeVar("_Section")
# Limits a scenario must respect, with the reason the message gives.
MAX_TIME_STEP = 0.01  # s: beyond ~10 ms the compliant ball constraints open (1.1 mm at 20 ms)
MAX_RUN_BYTES = 2 * 1024 ** 3  # what one run may take in memory (peak resident set)
# A whole `gsp-drake simulate` run's peak RSS (logs, metrics, .npz, plot, replay) is at most
# RUN_FIXED_BYTES + RUN_BYTES_PER_STEP x steps: measured by scripts/run_memory_benchmark.py
# (complex_trajectory, PD and the proposed controller with its FK estimator, with and without
# --html, 5-60 s at 1 ms: fixed 486 MiB on a first run, which compiles the numba kernels, and
# 1788 bytes a step; rounded up, for the faults' and the drives' extra logs). The desired
# trajectory is a degree-1 B-spline (~300 B a step; a PiecewisePolynomial took ~7.5 KB).
RUN_FIXED_BYTES = 500 * 1024 ** 2  # imports, Drake, compiling kernels, the Diagrams, Meshcat
RUN_BYTES_PER_STEP = 2400


MAX_BASE_CHAIN = 32  # `base:` links a scenario may follow (the loader recurses per link)

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"  # LCM's default group, kept on the host


@dataclasses.dataclass
class HardwareLinkConfig:
    """The station-controller link over LCM (``gsp-drake hardware-sim`` / ``control``).

    - ``command_expire`` (s): a command older than this (station time minus the answered
      status's time) is not applied: the drives hold the platform instead;
    - ``status_expire`` (s): the controller counts a status that arrives more than this
      after the one before it as late (the link stalled: the two programs' clocks need not
      agree, so the arrival gap is what it can measure);
    - ``status_fault_limit``: that many late or missing statuses in a row make the controller
      send ``hold`` and stop (exit 1);
    - ``status_timeout`` (s): no status for this long ends the controller (exit 1), and a
      station waits that long for a controller's first command before it holds and counts;
    - ``hold_frequency`` (rad/s), ``hold_damping_ratio``, ``hold_integral`` (1/s): the
      drives' own position loop that holds the platform where the hold began, a PID on the
      leg lengths about the lengths latched then. Its gains are the platform's leg-space
      inertia A at home (the nominal model's, plus the drives' reflected inertia) times
      w^2, 2 zeta w and w^2 w_i, so each mode brakes alike: Table 1's modes span 0.29 to
      2.2 kg, and a gain per leg either rings on the light ones or is slow on the heavy
      ones. The integral from zero finds the static load. Measured in Case 2
      (``scripts/hold_study.py``), the platform stays within 0.3 mm of where the hold
      began (0.4 mm with electric drives, whose reflected inertia the gains include).
    - ``controller_release`` (s): a controller owns the station's session from its first
      valid command until it sends ``hold`` or ``stop`` or is silent this long; meanwhile
      another controller's commands are refused (``FAULT_OTHER_CONTROLLER``);
    - ``max_command_rate``: messages on the command channel the station reads in one
      control period; more are counted (``dropped_over_rate``) and dropped undecoded, so a
      flood cannot take the station's cycle;
    - ``force_limit`` (N): the station clamps every force to this (``FAULT_FORCE_CLAMPED``);
      None: the legs' effort limit (the geometry's ``max_leg_force``);
    - ``velocity_limit`` (m/s), ``stroke_margin`` (m): a leg faster than this, or within
      this of either end of its stroke, triggers a protective stop (the hold, until the
      controller re-arms with ``hold`` then ``run``). The defaults are 1.5 times the
      fastest leg of the shipped controllers in the shipped scenarios (1.9 m/s, linear
      SMC's first transient; the desired motions stay under 0.3 m/s) and a twenty-fifth of
      the stroke (those runs stay 0.16 m or more inside it).
    """

    command_expire: float = 0.005
    status_expire: float = 0.005
    status_fault_limit: int = 20
    status_timeout: float = 1.0
    hold_frequency: float = 400.0
    hold_damping_ratio: float = 1.0
    hold_integral: float = 50.0
    controller_release: float = 0.5
    max_command_rate: int = 20
    force_limit: float | None = None
    velocity_limit: float = 3.0
    stroke_margin: float = 0.02

    def validate(self, *, time_step: float) -> "HardwareLinkConfig":
        """ValueError naming the field (``hardware.NAME``) and its value for a limit a link
        cannot run with; the hold's frequency must be below half the rate of the loop's
        ``time_step`` (s), and its integral gain below 2 ζ ω (or the hold loop is unstable).

        Returns:
            This section (checked).
        """
        check_number("hardware.command_expire", self.command_expire, low=0.0, high=10.0,
                     low_open=True)
        check_number("hardware.status_expire", self.status_expire, low=0.0, high=10.0,
                     low_open=True)
        check_number("hardware.status_timeout", self.status_timeout, low=0.0, high=600.0,
                     low_open=True)
        if not is_integer(self.status_fault_limit) or self.status_fault_limit < 1:
            _bad("hardware.status_fault_limit", self.status_fault_limit,
                 "must be a positive integer")
        check_number("hardware.hold_frequency", self.hold_frequency, low=0.0,
                     high=0.5 / time_step, low_open=True)
        check_number("hardware.hold_damping_ratio", self.hold_damping_ratio, low=0.0,
                     high=10.0)
        check_number("hardware.hold_integral", self.hold_integral, low=0.0)
        if self.hold_integral > 0 and \
                self.hold_integral >= 2.0 * self.hold_damping_ratio * self.hold_frequency:
            _bad("hardware.hold_integral", self.hold_integral, "must be below 2 "
                 "hold_damping_ratio hold_frequency, or the hold loop is unstable")
        check_number("hardware.controller_release", self.controller_release, low=0.0,
                     high=600.0, low_open=True)
        if not is_integer(self.max_command_rate) or self.max_command_rate < 1:
            _bad("hardware.max_command_rate", self.max_command_rate,
                 "must be a positive integer (messages per control period)")
        if self.force_limit is not None:
            check_number("hardware.force_limit", self.force_limit, low=0.0, high=1e7,
                         low_open=True)
        check_number("hardware.velocity_limit", self.velocity_limit, low=0.0, high=100.0,
                     low_open=True)
        check_number("hardware.stroke_margin", self.stroke_margin, low=0.0, high=1.0)
        return self


def _bad(field: str, value: object, why: str) -> typing.NoReturn:
    """ValueError ``"{field} = {value!r}: {why}"`` (a scenario adds its name in front)."""
    raise ValueError(f"{field} = {value!r}: {why}")


def check_run_memory(duration: float, time_step: float) -> None:
    """ValueError naming ``duration`` (s) when a run of it at ``time_step`` (s) would take
    more than ``MAX_RUN_BYTES`` (the measured peak: ``RUN_FIXED_BYTES`` and
    ``RUN_BYTES_PER_STEP``); what a scenario checks, and a motion file from its two ends."""
    steps = duration / time_step
    estimate = RUN_FIXED_BYTES + steps * RUN_BYTES_PER_STEP  # the measured rate
    if estimate > MAX_RUN_BYTES:
        _bad("duration", duration,
             f"{steps:.3g} steps of {time_step:g} s would log {_bytes(estimate)}, "
             f"more than the {_bytes(MAX_RUN_BYTES)} a run may use")


def _plant_config() -> MultibodyPlantConfig:
    return MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap")


SHIPPED_GEOMETRIES = {"table1": "gsp_table1.yaml"}  # name -> models/ file


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # the loop returns at PiB


@dataclasses.dataclass(eq=False)
class ScenarioConfig:
    """Everything that defines a run, one dataclass overlaid from YAML (Drake's
    ``Scenario`` pattern, ``yaml_load_typed(defaults=)``).

    Attributes:
        description: A line for people.
        duration: Seconds of simulated time, a whole number of steps.
        time_step: The loop's period and the discrete plant's step (s).
        fk_mode: The FK estimator's start: "warm" (the last pose) or "svr" (the learned guess).
        trajectory: The desired pose as sums of terms per axis (``TrajectoryConfig``).
        disturbance: The external wrench on the platform (``DisturbanceConfig``).
        uncertainty: How the simulated plant differs from the model (``UncertaintyConfig``).
        faults: Sensor and actuator faults (``FaultsConfig``).
        geometry: The platform: None (Table 1), a shipped name, a YAML path or its fields.
        controller: The controller (``ControllerConfig``), or None.
        plant_config: Drake's ``MultibodyPlantConfig`` (SAP, the loop's step).
        simulator_config: Drake's ``SimulatorConfig``.
        random_seed: Seeds every random source of the run.
        drives: The legs' drives (``DriveConfig``).
        lcm_url: The LCM bus of ``hardware-sim`` and ``control``.
        hardware: The station-controller link's limits and hold (``HardwareLinkConfig``).
        name: The scenario's name (its file's stem).
    """

    description: str = ""
    duration: float = 2.0
    time_step: float = 1e-3
    fk_mode: str = "warm"
    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    uncertainty: UncertaintyConfig = dataclasses.field(default_factory=UncertaintyConfig)
    faults: FaultsConfig = dataclasses.field(default_factory=FaultsConfig)
    # The platform: None (Table 1), a shipped name ("table1"), a geometry YAML path (relative
    # to the scenario file) or the geometry file's fields inline (a mapping).
    geometry: typing.Any = None
    # The controller (a ControllerConfig: a name or module:Class, and parameters); the CLI's
    # --controller overrides it.
    controller: typing.Any = None
    # Drake's own schemas: the plant (time_step must equal ours; SAP, which the ball
    # constraints need) and the Simulator (target_realtime_rate, publish_every_time_step ...).
    plant_config: MultibodyPlantConfig = dataclasses.field(default_factory=_plant_config)
    simulator_config: SimulatorConfig = dataclasses.field(default_factory=SimulatorConfig)
    # Every random source of the run (sensor noise) through Drake's RandomGenerator and the
    # Diagram's random Context: the seed alone reproduces a noisy run.
    random_seed: int = 0
    # The legs' drives: ideal force sources (the paper's) or electric (station.drives).
    drives: DriveConfig = dataclasses.field(default_factory=DriveConfig)
    # The LCM bus of hardware-sim and control (LCM is unauthenticated: keep ttl=0, the host).
    lcm_url: str = DEFAULT_LCM_URL
    hardware: HardwareLinkConfig = dataclasses.field(default_factory=HardwareLinkConfig)
    name: str = ""

    def validate(self) -> "ScenarioConfig":
        """Raises ValueError naming the field and its value for anything a run cannot use:
        each section's own checks (``validate``), and what ties the fields together (the
        duration a whole number of steps whose logs fit in memory, the plant's step the
        loop's, a fault's or the disturbance's time within the run, the hold's frequency
        below half the loop's rate).

        Returns:
            This scenario (checked).
        """
        try:
            self._check_run()
            self._section("uncertainty", UncertaintyConfig).validate()
            check_disturbance(self.disturbance, duration=self.duration)
            self._section("faults", FaultsConfig).validate(duration=self.duration)
            self._section("trajectory", TrajectoryConfig).validate()
            self._check_plant()
            self._section("drives", DriveConfig).validate()
            if not isinstance(self.lcm_url, str) or "://" not in self.lcm_url:
                _bad("lcm_url", self.lcm_url,
                     f"must be an LCM URL such as {DEFAULT_LCM_URL} or memq://")
            self._section("hardware", HardwareLinkConfig).validate(time_step=self.time_step)
            if self.controller is not None:
                if not isinstance(self.controller, ControllerConfig):
                    _bad("controller", self.controller, "must be {name: ..., parameters: {...}}")
                self.controller.validate()
            if self.geometry is not None and not isinstance(self.geometry, (str, dict)):
                _bad("geometry", self.geometry,
                     "must be a shipped name, a YAML path or the fields")
        except ValueError as error:
            raise ValueError(f"scenario {self.name}: {error}") from None
        return self

    def _section(self, name: str, kind: type[_Section]) -> _Section:
        """The section ``name``, refused unless it is a ``kind``."""
        section = getattr(self, name)
        if not isinstance(section, kind):
            raise ValueError(f"{name} = {shorten(section)}: must be a {kind.__name__}")
        return section

    def _check_run(self) -> None:
        """The run's step and length: a whole number of steps whose logs fit in memory."""
        check_number("duration", self.duration, low=0.0, low_open=True)
        check_number("time_step", self.time_step, low=0.0, high=MAX_TIME_STEP, low_open=True)
        steps = self.duration / self.time_step
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            _bad("duration", self.duration,
                 f"must be a whole number of time steps ({self.time_step:g} s)")
        check_run_memory(self.duration, self.time_step)
        if self.fk_mode not in ("svr", "warm"):
            _bad("fk_mode", self.fk_mode, "must be 'svr' or 'warm'")

    def _check_plant(self) -> None:
        """The seed of the run's random sources, Drake's plant config (its step is the
        loop's, its solver SAP) and the Simulator's integration scheme (one Drake knows: an
        unknown one failed only in ``ApplySimulatorConfig``)."""
        if not is_integer(self.random_seed) or not 0 <= self.random_seed < 2 ** 32:
            _bad("random_seed", self.random_seed, "must be an integer in [0, 2**32)")
        if self.plant_config.time_step != self.time_step:
            _bad("plant_config.time_step", self.plant_config.time_step,
                 f"must equal time_step ({self.time_step:g} s): set time_step, the loop's "
                 "period, which the plant's step is")
        if self.plant_config.discrete_contact_approximation != "sap":
            _bad("plant_config.discrete_contact_approximation",
                 self.plant_config.discrete_contact_approximation,
                 "must be 'sap' (the ball constraints need Drake's SAP solver)")
        schemes = GetIntegrationSchemes()
        if self.simulator_config.integration_scheme not in schemes:
            _bad("simulator_config.integration_scheme",
                 self.simulator_config.integration_scheme, f"must be one of {schemes}")

    def __eq__(self, other: object) -> bool:
        # Drake's config structs compare by identity: compare the plain data.
        if not isinstance(other, ScenarioConfig):
            return NotImplemented
        return scenario_data(self) == scenario_data(other)

    def station_config(self) -> StationConfig:
        """The station's section of this scenario.

        Returns:
            A ``StationConfig`` holding this scenario's own objects (not copies).
        """
        return StationConfig(time_step=self.time_step, faults=self.faults,
                             disturbance=self.disturbance, drives=self.drives,
                             uncertainty=self.uncertainty)

    def stack_config(self) -> StackConfig:
        """The controller stack's section of this scenario.

        Returns:
            A ``StackConfig`` of this scenario's step, FK mode and controller.
        """
        return StackConfig(time_step=self.time_step, fk_mode=self.fk_mode,
                           controller=self.controller)

    def load_geometry(self) -> "GspGeometry":
        """The scenario's platform (ValueError naming the field).

        Returns:
            The ``GspGeometry`` of its ``geometry`` field (Table 1 for None).
        """
        from gsp_drake.geometry import GspGeometry
        from gsp_drake.resources import model_file

        if self.geometry is None:
            return GspGeometry.default()
        try:
            if isinstance(self.geometry, dict):
                return _inline_geometry(self.geometry)
            if self.geometry in SHIPPED_GEOMETRIES:
                return GspGeometry.from_yaml(model_file(SHIPPED_GEOMETRIES[self.geometry]))
            return GspGeometry.from_yaml(self.geometry)
        except ValueError as error:
            raise ValueError(f"scenario {self.name}: geometry: {error}") from None

    def with_overrides(self, **changes: typing.Any) -> "ScenarioConfig":
        """A copy with top-level fields replaced.

        Args:
            **changes: Top-level fields and their new values.

        Returns:
            The new scenario, validated.
        """
        return dataclasses.replace(copy.deepcopy(self), **changes).validate()


def _inline_geometry(fields: dict[str, typing.Any]) -> "GspGeometry":
    import tempfile

    from gsp_drake.geometry import GspGeometry

    with tempfile.TemporaryDirectory() as folder:  # the one reader of geometry fields
        path = Path(folder) / "geometry.yaml"
        path.write_text(yaml.safe_dump(fields))
        return GspGeometry.from_yaml(path)


def _type_problems(raw: object, schema: typing.Any, prefix: str = "") -> str | None:
    """Names the first field of a YAML mapping ``raw`` whose value cannot have the schema's
    type (pydrake's loader says "could not convert string to float" without the field)."""
    if not isinstance(raw, dict) or not dataclasses.is_dataclass(schema):
        return None
    hints = typing.get_type_hints(schema)
    for key, value in raw.items():
        kind = hints.get(key)
        if kind is None:
            continue  # the loader names unknown fields itself
        options = [a for a in typing.get_args(kind) if a is not type(None)] \
            if typing.get_origin(kind) in (typing.Union, types.UnionType) else [kind]
        if value is None and len(options) < len(typing.get_args(kind) or [0, 0]):
            continue
        where = f"{prefix}{key}"
        for option in options:
            origin = typing.get_origin(option)
            if option is typing.Any or not (option in (float, int, str) or origin is list
                                            or dataclasses.is_dataclass(option)):
                break  # Drake's own schemas (plant_config ...): its loader names their fields
            if option is float and reads_as_float(value):
                break
            if option is int and isinstance(value, int) and not isinstance(value, bool):
                break
            if option is str and isinstance(value, str):
                break
            if origin is list and isinstance(value, list):
                (item,) = typing.get_args(option)
                for k, element in enumerate(value):
                    problem = _type_problems(element, item, f"{where}[{k}].") \
                        if dataclasses.is_dataclass(item) else None
                    if problem:
                        return problem
                    if item is float and not reads_as_float(element):
                        return f"{where}[{k}] = {element!r}: must be a number"
                break
            if dataclasses.is_dataclass(option) and isinstance(value, dict):
                problem = _type_problems(value, option, f"{where}.")
                if problem:
                    return problem
                break
        else:
            names = {float: "a number", int: "an integer", str: "text"}
            wanted = " or ".join(names.get(o, getattr(o, "__name__", str(o))) for o in options)
            return f"{where} = {value!r}: must be {wanted}"
    return None


def scenario_names() -> list[str]:
    """The shipped scenarios' names.

    Returns:
        The stems of ``gsp_drake/simulation/scenarios/*.yaml``, sorted.
    """
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def _scenario_path(name_or_path: str | Path, relative_to: str | Path | None = None) -> Path:
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        if name_or_path not in scenario_names():
            raise ValueError(f"unknown scenario {shorten(name_or_path)!r}: choose one of "
                             f"{scenario_names()} or give a YAML file")
        return scenario_dir() / f"{name_or_path}.yaml"
    if relative_to is not None and not path.is_absolute():
        path = Path(relative_to) / path
    if not path.is_file():
        raise ValueError(f"no scenario file {path}")
    return path


# Fields read by our code, not drake's loader: free-form or merged over a base.
_OWN_FIELDS = ("base", "geometry", "controller")
_REPLACED = {"faults.sensor_noise_seed": "random_seed (one seed for every random source of "
                                         "the run)"}


def _overlay(config: ScenarioConfig, raw: object, where: str, folder: Path | None
             ) -> ScenarioConfig:
    """``config`` with the YAML mapping ``raw`` written over it (only what ``raw`` says)."""
    if not isinstance(raw, dict):
        raise ValueError(f"malformed {where}: must be a mapping of scenario fields")
    for key, replacement in _REPLACED.items():
        section, field = key.split(".")
        if isinstance(raw.get(section), dict) and field in raw[section]:
            raise ValueError(f"{where}: {key} is replaced by {replacement}")
    own = {k: raw[k] for k in _OWN_FIELDS if k in raw}
    rest = {k: v for k, v in raw.items() if k not in _OWN_FIELDS}
    try:
        problem = _type_problems(rest, ScenarioConfig)
        if problem:
            raise ValueError(problem)
        config = yaml_load_typed(schema=ScenarioConfig, data=yaml.safe_dump(rest),
                                 defaults=copy.deepcopy(config))
    except (RuntimeError, TypeError, ValueError, yaml.YAMLError) as error:
        raise ValueError(f"malformed {where}: {one_line(error)}") from None
    if "time_step" in rest and "plant_config" not in rest:
        config.plant_config.time_step = config.time_step  # one source: the loop's period
    if "geometry" in own:
        geometry = own["geometry"]
        if isinstance(geometry, str) and geometry not in SHIPPED_GEOMETRIES:
            if not geometry.endswith((".yaml", ".yml")):
                raise ValueError(f"{where}: geometry = {shorten(geometry)!r}: give a shipped "
                                 f"name {sorted(SHIPPED_GEOMETRIES)} or a YAML path")
            path = Path(geometry)
            geometry = str(path if path.is_absolute() or folder is None else folder / path)
        elif geometry is not None and not isinstance(geometry, (str, dict)):
            raise ValueError(f"{where}: geometry = {shorten(geometry)}: must be a shipped "
                             "name, a YAML path or the geometry's fields")
        config.geometry = geometry
    if own.get("controller") is not None:
        given = own["controller"]
        if isinstance(given, str):
            given = {"name": given}
        if not isinstance(given, dict) or set(given) - {"name", "parameters"} or \
                not isinstance(given.get("parameters", {}), dict):
            raise ValueError(f"{where}: controller = {shorten(given)}: must be a name or "
                             "{name: NAME, parameters: {...}}")
        before = config.controller or ControllerConfig()
        same = given.get("name", before.name) == before.name
        config.controller = ControllerConfig(
            name=given.get("name", before.name),
            parameters={**(before.parameters if same else {}), **given.get("parameters", {})})
    return config


def load_scenario(name_or_path: str | Path, *, overlay: str | None = None,
                  _chain: tuple[Path, ...] = ()) -> "ScenarioConfig":
    """A scenario by name (gsp_drake/simulation/scenarios/NAME.yaml) or from a YAML path.

    A file may start from another (``base: complex_trajectory`` or a path, relative to it) and
    write only what differs (``yaml_load_typed(..., defaults=)``).

    Args:
        name_or_path: A shipped scenario's name or a scenario YAML file.
        overlay: A YAML mapping written over the result (the CLI's ``--scenario-text``).

    Returns:
        The validated ``ScenarioConfig`` (ValueError naming the file and field otherwise).
    """
    path = _scenario_path(name_or_path, _chain[-1].parent if _chain else None)
    if path.resolve() in [p.resolve() for p in _chain]:
        raise ValueError(f"scenario {path}: its base chain comes back to itself "
                         f"({' -> '.join(str(p) for p in (*_chain, path))})")
    if len(_chain) > MAX_BASE_CHAIN:
        raise ValueError(f"scenario {_chain[0]}: its base chain is more than {MAX_BASE_CHAIN} "
                         f"bases deep (at {path}); start from a scenario nearer its end")
    raw, _ = files.read_yaml(path, "scenario file")
    base = ScenarioConfig()
    if isinstance(raw, dict) and raw.get("base") is not None:
        if not isinstance(raw["base"], str):
            raise ValueError(f"{path}: base = {shorten(raw['base'])}: a scenario name or path")
        base = load_scenario(raw["base"], _chain=(*_chain, path))
        base.name = ""
    config = _overlay(base, raw, f"scenario file {path}", path.parent)
    config.name = (raw.get("name") if isinstance(raw, dict) else None) or path.stem
    if not overlay:
        return _checked(config, where=str(path))
    over = _overlay(config, files.parse_yaml(overlay, "`overlay`"), "`overlay`", Path.cwd())
    try:
        return _checked(over, where="`overlay`")
    except ValueError as error:
        _checked(config, where=str(path))  # the file's own problem is the file's
        raise error from None  # the file alone passes: the text's value is refused


def _checked(config: ScenarioConfig, *, where: str) -> ScenarioConfig:
    """``config`` validated, its geometry and controller loaded (a missing or bad geometry
    file, an unknown controller refused now, by name); ValueError prefixed by ``where``,
    the file or text that gave it."""
    try:
        config.validate()
        config.load_geometry()
        if config.controller is not None and config.controller.name:
            from gsp_drake.control.registry import check_controller

            try:
                check_controller(config.controller.name, config.controller.parameters)
            except ValueError as error:
                raise ValueError(f"scenario {config.name}: controller: {error}") from None
        return config
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def dump_scenario(scenario: ScenarioConfig) -> str:
    """The scenario as YAML that ``parse_scenario`` reads back to an equal one (what a sweep
    sends its workers)."""
    data = scenario_data(scenario)
    return yaml.safe_dump(data, sort_keys=False)


def scenario_data(scenario: ScenarioConfig) -> dict[str, typing.Any]:
    """Plain data of every field (Drake's config structs through their own YAML dump)."""
    from pydrake.common.yaml import yaml_dump_typed

    data = {}
    for field in dataclasses.fields(ScenarioConfig):
        value = getattr(scenario, field.name)
        if field.name in ("plant_config", "simulator_config"):
            data[field.name] = yaml.safe_load(yaml_dump_typed(value))
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            data[field.name] = dataclasses.asdict(value)
        else:
            data[field.name] = copy.deepcopy(value)
    return data


def parse_scenario(text: str) -> ScenarioConfig:
    """The scenario of ``dump_scenario``'s text (validated)."""
    raw = files.parse_yaml(text, "scenario text")
    config = _overlay(ScenarioConfig(), {k: v for k, v in raw.items() if k != "name"},
                      "scenario text", None)
    config.name = raw.get("name", "")
    return config.validate()


def run_steps(scenario: ScenarioConfig) -> int:
    """How many steps of ``time_step`` the scenario's duration takes."""
    return int(round(scenario.duration / scenario.time_step))


def desired_samples(scenario: ScenarioConfig, geometry: "GspGeometry") -> DesiredSamples:
    """The desired samples of the scenario's trajectory on the platform ``geometry`` (the
    one its model assumes), the closed-form values at every step of the run and one step past
    its end (the Simulator evaluates the last step's outputs at t_end): the one definition of
    what a run tracks, for the closed loop and for both programs over LCM."""
    return DesiredSamples.evaluate(PoseTrajectory(geometry, scenario.trajectory),
                                   scenario.time_step, run_steps(scenario) + 1)
