"""Motion cueing: the classical washout filter (Reid & Nahon) as a discrete-time Drake Diagram.

A driving or flight simulator feels right when the platform gives the driver's vestibular
system the vehicle's specific force f = a − g (m/s², what an accelerometer at the head reads: a
vehicle at rest reads f = (0, 0, +9.81)) and angular velocity ω (rad/s), both in the head frame
(x forward, y left, z up), as far as the workspace allows. The classical algorithm (Reid &
Nahon 1985, 1986; Nahon & Reid 1990) splits them into three channels:

- translational: the specific force not already rendered by gravity through the platform's
  current attitude, scaled and limited, high-pass filtered (2nd order, then a 1st-order
  washout) and integrated twice to the platform's position, which returns to home after any
  sustained acceleration;
- tilt coordination: the low-passed longitudinal and lateral specific force rendered as a
  sustained pitch and roll of the platform (gravity along the tilted platform gives the
  sustained part), rate-limited below the semicircular canals' threshold so that the tilt is
  not felt as a rotation;
- rotational: the angular velocity scaled, limited, high-pass filtered and integrated to an
  attitude, added to the tilt.

Frames: the base frame B has z up; the head frame is the platform frame P, which at home is
parallel to B. Attitudes are roll-pitch-yaw (φ, θ, ψ) with R_BP = Rz(ψ) Ry(θ) Rx(φ), as
``gsp_drake.kinematics.poses.rpy_quaternion``. With y to the left a positive pitch is nose-down,
so a forward specific force f_x > 0 (the driver pressed into the seat back) is rendered by the
nose-up tilt θ = −asin(f_x/g), and a leftward one f_y > 0 by the roll φ = asin(f_y/g) (right
side down): in both cases gravity along the tilted platform, g R_BPᵀ e_z = g (−sin θ,
cos θ sin φ, cos θ cos φ), has the sign of the vehicle's specific force.
"""

import dataclasses
import math
from typing import Any

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, asin, cos, sin
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    AffineSystem,
    Gain,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    Saturation,
    SymbolicVectorSystem,
    VectorLog,
)
from scipy.signal import cont2discrete

from gsp_drake.errors import shorten

STANDARD_GRAVITY = 9.81  # m/s², the value the motion files use (a vehicle at rest reads fz = +9.81)
MAX_TIME_STEP = 0.1  # s: the filter runs at the loop's period, at least the 10 Hz input rate

_AXES = ("x", "y", "z")


def _three(name: str, value: Any, *, allow_zero: bool = False) -> tuple[float, ...]:
    """A per-axis field as a tuple of 3 positive (or non-negative) finite floats; a scalar is
    taken for every axis."""
    try:
        array = np.broadcast_to(np.asarray(value, dtype=float), (3,))
    except (TypeError, ValueError):
        raise ValueError(f"CueingParameters.{name} must be a number or 3 numbers (x, y, z), "
                         f"got {shorten(value)}") from None
    bad = ~np.isfinite(array) | ((array < 0) if allow_zero else (array <= 0))
    if np.any(bad):
        need = "non-negative" if allow_zero else "positive"
        raise ValueError(f"CueingParameters.{name} must be {need} and finite, got "
                         f"{shorten(value)}")
    return tuple(float(v) for v in array)


def _scalar(name: str, value: Any, low: float, high: float, *, low_open: bool = True,
            high_open: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"CueingParameters.{name} must be a number, got "
                         f"{shorten(value)}") from None
    above = number > low if low_open else number >= low
    below = number < high if high_open else number <= high
    if not (math.isfinite(number) and above and below):
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ValueError(f"CueingParameters.{name} = {shorten(value)}: must be in {interval}")
    return number


@dataclasses.dataclass(frozen=True)
class CueingParameters:
    """The classical washout's parameters. Per-axis fields take 3 values (x, y, z for the
    translational channel; roll, pitch, yaw for the rotational one) or one for every axis.

    The structure is Reid & Nahon's classical algorithm (Reid, L. D. & Nahon, M. A., "Flight
    simulation motion-base drive algorithms", Parts 1-3, UTIAS Reports 296, 307, 319,
    1985-1986; Nahon, M. A. & Reid, L. D., "Simulator motion-drive algorithms: a designer's
    perspective", J. Guidance, Control, and Dynamics 13(2), 1990; Grant, P. R. & Reid, L. D.,
    "Motion washout filter tuning: rules and requirements", J. Aircraft 34(2), 1997). The
    values start from those common to the public implementations surveyed for the project
    (2nd-order translational high-pass ωn = 1.25 rad/s, ζ = 0.707 with a 0.125 rad/s
    washout; tilt low-pass ωn = 1.25 rad/s; rotational high-pass 5 rad/s; run at 100 Hz) and
    the tilt-rate limit commonly used with it (3 °/s, about the semicircular canals'
    threshold for rotation; Telban & Cardullo, NASA CR-2005-213747, 2005, review both), and
    depart from them where this platform needs it, each for the reason given:

    - ``translational_frequency`` 1.25 rad/s, ``translational_damping`` 0.707,
      ``translational_washout`` 0.125 rad/s: the survey's. A higher corner was tried (2.5
      rad/s, critically damped, 0.25 rad/s washout: half the excursion per m/s²) and
      measured worse where it matters: below its corner a high-pass leads in phase, and at a
      lane change's 0.3 Hz its lateral cue turned against the vehicle's (perceived lateral
      error 1.45 against 1.38 m/s² RMS), with the braking stop, the take-off roll and the
      turn unchanged.
    - ``translational_scale`` 0.25 and ``translational_limit`` 0.5 m/s² (after scaling):
      with this high-pass a sustained step A moves the platform by about A/ωn² = 0.64 m per
      m/s² before the washout brings it back, against the ±0.16 m box this platform reaches
      in every direction at once (Table 1, ``gsp-drake workspace``). These round values keep
      every shipped manoeuvre at least 4 cm inside the stroke at 1 kHz (the braking stop, the
      tightest, would allow 1.25 times this cue at a 1 cm margin: ``workspace_scale``); the
      room is left for the closed loop's tracking error and for harsher user manoeuvres.
    - ``tilt_gain`` 1 (full tilt coordination: a sustained 1 m/s² gives asin(1/9.81) = 5.85°),
      ``tilt_frequency`` 1.25 rad/s with ``tilt_damping`` 1.0 (the survey's frequency,
      critically damped so the tilt never overshoots what the vehicle's force asks),
      ``tilt_limit_deg`` 20° (asin: at most 3.36 m/s² sustained; the platform reaches ±37° of
      pitch alone, and the tilt must leave room for translation), ``tilt_rate_limit_deg_s``
      3 °/s.
    - ``rotational_frequency`` 1.0 rad/s, 2nd order with ``rotational_damping`` 0.7, not a
      1st-order 5 rad/s: a 1st-order high-pass integrated leaves a sustained rate (a turn's
      yaw rate) as a permanent attitude ω/ωb; the 2nd order brings the attitude back to
      zero, and at 1 rad/s (0.16 Hz) it passes the onset of a roll-in, where the canals
      feel best, instead of cutting everything below 0.8 Hz.
    - ``rotational_scale`` 1, ``rotational_limit`` 0.5 rad/s (≈ 29 °/s, beyond the shipped
      manoeuvres' rates: only an aerobatic input is clipped).
    """

    gravity: float = STANDARD_GRAVITY
    translational_scale: tuple = (0.25, 0.25, 0.25)
    translational_limit: tuple = (0.5, 0.5, 0.5)  # m/s², after scaling
    translational_frequency: tuple = (1.25, 1.25, 1.25)  # rad/s, ωn of the 2nd-order high-pass
    translational_damping: tuple = (0.707, 0.707, 0.707)
    translational_washout: tuple = (0.125, 0.125, 0.125)  # rad/s, ωb of the 1st-order washout
    tilt_gain: float = 1.0
    tilt_frequency: float = 1.25  # rad/s, ωn of the 2nd-order low-pass
    tilt_damping: float = 1.0
    tilt_limit_deg: float = 20.0
    tilt_rate_limit_deg_s: float = 3.0
    rotational_scale: tuple = (1.0, 1.0, 1.0)
    rotational_limit: tuple = (0.5, 0.5, 0.5)  # rad/s, after scaling
    rotational_frequency: tuple = (1.0, 1.0, 1.0)  # rad/s, ωn of the 2nd-order high-pass
    rotational_damping: tuple = (0.7, 0.7, 0.7)

    def __post_init__(self) -> None:
        for name, allow_zero in (("translational_scale", True), ("translational_limit", False),
                                 ("translational_frequency", False),
                                 ("translational_damping", False),
                                 ("translational_washout", False),
                                 ("rotational_scale", True), ("rotational_limit", False),
                                 ("rotational_frequency", False),
                                 ("rotational_damping", False)):
            object.__setattr__(self, name, _three(name, getattr(self, name),
                                                  allow_zero=allow_zero))
        for name, low, high, low_open in (("gravity", 0.0, 100.0, True),
                                          ("tilt_gain", 0.0, 10.0, False),
                                          ("tilt_frequency", 0.0, 1e3, True),
                                          ("tilt_damping", 0.0, 1e3, True),
                                          ("tilt_limit_deg", 0.0, 90.0, True),
                                          ("tilt_rate_limit_deg_s", 0.0, 1e3, True)):
            object.__setattr__(self, name, _scalar(name, getattr(self, name), low, high,
                                                   low_open=low_open,
                                                   high_open=name == "tilt_limit_deg"))

    @classmethod
    def default(cls) -> "CueingParameters":
        return cls()

    def with_translational_factor(self, factor: float) -> "CueingParameters":
        """The same filter with the translational scale and limit both times ``factor``: the
        whole translational cue scaled (what ``workspace_scale`` searches over)."""
        try:
            number = float(factor)
        except (TypeError, ValueError):
            number = math.nan
        if not (math.isfinite(number) and number >= 0):
            raise ValueError(f"translational factor must be non-negative and finite, got "
                             f"{shorten(factor)}")
        factor = number
        return dataclasses.replace(
            self, translational_scale=tuple(factor * s for s in self.translational_scale),
            translational_limit=tuple(max(factor, 1e-12) * s for s in
                                      self.translational_limit))


def _companion(denominator: np.ndarray | list[float]) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the controllable canonical form of a monic denominator s^n + a_{n-1} s^{n-1}
    + ... + a_0 (coefficients highest power first): x_{i+1}' = x_{i+2}, x_n' = −Σ a_i x_{i+1}
    + u, so that C = [b_0 ... b_{n-1}] gives the strictly proper numerator Σ b_i s^i."""
    a = np.asarray(denominator, float)[1:][::-1]  # a_0 ... a_{n-1}
    n = len(a)
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -a
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


def _discrete_bank(filters: list[tuple[np.ndarray | list[float], list[list[float]]]],
                   time_step: float) -> LinearSystem:
    """A discrete LinearSystem of independent SISO filters, one per axis, each given by
    (denominator, numerator rows): the continuous state space zero-order-hold discretised at
    ``time_step`` (exact for the held input the discrete loop gives). D = 0 (strictly proper
    numerators): its outputs are functions of its state only."""
    blocks_A, blocks_B, blocks_C = [], [], []
    for denominator, numerator in filters:
        A, B = _companion(denominator)
        blocks_A.append(A)
        blocks_B.append(B)
        blocks_C.append(np.atleast_2d(numerator))
    n = sum(len(A) for A in blocks_A)
    A = np.zeros((n, n))
    B = np.zeros((n, len(filters)))
    rows = blocks_C[0].shape[0]
    C = np.zeros((rows * len(filters), n))
    offset = 0
    for k, (Ak, Bk, Ck) in enumerate(zip(blocks_A, blocks_B, blocks_C)):
        size = len(Ak)
        A[offset:offset + size, offset:offset + size] = Ak
        B[offset:offset + size, k:k + 1] = Bk
        # Output rows grouped by kind: row r of axis k goes to r * axes + k.
        for r in range(rows):
            C[r * len(filters) + k, offset:offset + size] = Ck[r]
        offset += size
    D = np.zeros((C.shape[0], B.shape[1]))
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), time_step, method="zoh")
    return LinearSystem(Ad, Bd, Cd, Dd, time_step)


def translational_filter_denominator(frequency: float, damping: float,
                                     washout: float) -> np.ndarray:
    """(s² + 2ζωn s + ωn²)(s + ωb), highest power first: the translational high-pass
    s³/den takes the acceleration, s/den gives the position it integrates to twice."""
    return np.polymul([1.0, 2.0 * damping * frequency, frequency ** 2], [1.0, washout])


def _rotation_matrix(phi: Expression, theta: Expression,
                     psi: Expression) -> list[list[Expression]]:
    """R_BP = Rz(ψ) Ry(θ) Rx(φ) as 3×3 nested lists of Expressions."""
    cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
    cp, sp = cos(psi), sin(psi)
    return [[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf]]


def _gravity_residual_system(gravity: float) -> SymbolicVectorSystem:
    """e = f − g R_BPᵀ e_z from [vehicle_motion (6); attitude (3)]: the specific force the
    platform's current attitude does not already give through gravity."""
    u = MakeVectorVariable(9, "u")
    phi, theta = u[6], u[7]
    rendered = [-gravity * sin(theta), gravity * cos(theta) * sin(phi),
                gravity * cos(theta) * cos(phi)]
    return SymbolicVectorSystem(input=u, output=[u[i] - rendered[i] for i in range(3)])


def _rotate_to_base_system() -> SymbolicVectorSystem:
    """a_B = R_BP d from [d (3); attitude (3)]."""
    u = MakeVectorVariable(6, "u")
    R = _rotation_matrix(u[3], u[4], u[5])
    return SymbolicVectorSystem(input=u, output=[
        R[i][0] * u[0] + R[i][1] * u[1] + R[i][2] * u[2] for i in range(3)])


def _asin_system(size: int) -> SymbolicVectorSystem:
    u = MakeVectorVariable(size, "u")
    return SymbolicVectorSystem(input=u, output=[asin(u[i]) for i in range(size)])


def _quaternion_system() -> SymbolicVectorSystem:
    """(roll, pitch, yaw) -> (qw, qx, qy, qz) of Rz(ψ) Ry(θ) Rx(φ)."""
    u = MakeVectorVariable(3, "u")
    cr, sr = cos(0.5 * u[0]), sin(0.5 * u[0])
    cp, sp = cos(0.5 * u[1]), sin(0.5 * u[1])
    cy, sy = cos(0.5 * u[2]), sin(0.5 * u[2])
    return SymbolicVectorSystem(input=u, output=[
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy])


def _check_time_step(time_step: Any) -> float:
    try:
        time_step = float(time_step)
    except (TypeError, ValueError):
        raise ValueError(f"time_step must be a number, got {shorten(time_step)}") from None
    if not (math.isfinite(time_step) and 0 < time_step <= MAX_TIME_STEP):
        raise ValueError(f"time_step = {time_step!r}: must be in (0, {MAX_TIME_STEP}] s")
    return time_step


def _check_home(home_position: Any) -> np.ndarray:
    try:
        home = np.array(home_position, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"home_position must be 3 numbers, got {shorten(home_position)}") \
            from None
    if home.shape != (3,) or not np.all(np.isfinite(home)):
        raise ValueError(f"home_position must be 3 finite numbers (m), got "
                         f"{shorten(home_position)}")
    return home


def _add_rotational_channel(builder: DiagramBuilder, *, parameters: CueingParameters,
                            time_step: float) -> LinearSystem:
    """Step 1 of ``make_cueing_filter``: scale, limit and high-pass the angular velocity into
    the rotational attitude; exports the diagram's ``vehicle_motion`` input. Returns the
    filter bank, whose output is (φ_r, θ_r, ψ_r)."""
    p, h = parameters, time_step
    add = builder.AddNamedSystem
    rotational_input = np.zeros((3, 6))
    rotational_input[:, 3:] = np.diag(p.rotational_scale)
    rot_scale = add("rotational_scale", MatrixGain(rotational_input))
    rot_limit = add("rotational_limit", Saturation(-np.array(p.rotational_limit),
                                                   np.array(p.rotational_limit)))
    rot_filter = add("rotational_filter", _discrete_bank(
        [([1.0, 2.0 * z * w, w * w], [[0.0, 1.0]])
         for w, z in zip(p.rotational_frequency, p.rotational_damping)], h))
    builder.ExportInput(rot_scale.get_input_port(), "vehicle_motion")
    builder.Connect(rot_scale.get_output_port(), rot_limit.get_input_port())
    builder.Connect(rot_limit.get_output_port(), rot_filter.get_input_port())
    return rot_filter


def _add_tilt_channel(builder: DiagramBuilder, *, parameters: CueingParameters,
                      time_step: float) -> LinearSystem:
    """Step 2 of ``make_cueing_filter``, tilt coordination: (roll target from f_y, pitch
    target from -f_x), in units of g, low-passed, limited, and followed at most at the tilt
    rate limit. Returns the tilt's state system, whose output is (φ_t, θ_t)."""
    p, h = parameters, time_step
    g = p.gravity
    add = builder.AddNamedSystem
    tilt_input = np.zeros((2, 6))
    tilt_input[0, 1] = p.tilt_gain / g
    tilt_input[1, 0] = -p.tilt_gain / g
    tilt_scale = add("tilt_scale", MatrixGain(tilt_input))
    w, z = p.tilt_frequency, p.tilt_damping
    tilt_lowpass = add("tilt_lowpass", _discrete_bank(
        [([1.0, 2.0 * z * w, w * w], [[w * w, 0.0]])] * 2, h))
    sine_limit = math.sin(math.radians(p.tilt_limit_deg))
    tilt_limit = add("tilt_limit", Saturation(np.full(2, -sine_limit), np.full(2, sine_limit)))
    tilt_target = add("tilt_target", _asin_system(2))
    step_limit = math.radians(p.tilt_rate_limit_deg_s) * h
    tilt_error = add("tilt_error", Adder(2, 2))
    tilt_negate = add("tilt_negate", Gain(-1.0, 2))
    tilt_step = add("tilt_rate_limit", Saturation(np.full(2, -step_limit),
                                                   np.full(2, step_limit)))
    tilt = add("tilt", LinearSystem(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), h))
    builder.ConnectInput("vehicle_motion", tilt_scale.get_input_port())
    builder.Connect(tilt_scale.get_output_port(), tilt_lowpass.get_input_port())
    builder.Connect(tilt_lowpass.get_output_port(), tilt_limit.get_input_port())
    builder.Connect(tilt_limit.get_output_port(), tilt_target.get_input_port())
    builder.Connect(tilt_target.get_output_port(), tilt_error.get_input_port(0))
    builder.Connect(tilt.get_output_port(), tilt_negate.get_input_port())
    builder.Connect(tilt_negate.get_output_port(), tilt_error.get_input_port(1))
    builder.Connect(tilt_error.get_output_port(), tilt_step.get_input_port())
    builder.Connect(tilt_step.get_output_port(), tilt.get_input_port())
    return tilt


def _add_attitude(builder: DiagramBuilder, *, rotational: LinearSystem,
                  tilt: LinearSystem) -> Adder:
    """Step 3 of ``make_cueing_filter``: attitude = rotational + tilt (the tilt has no
    yaw)."""
    add = builder.AddNamedSystem
    tilt_to_attitude = add("tilt_to_attitude", MatrixGain(np.eye(3, 2)))
    attitude = add("attitude", Adder(2, 3))
    builder.Connect(tilt.get_output_port(), tilt_to_attitude.get_input_port())
    builder.Connect(rotational.get_output_port(), attitude.get_input_port(0))
    builder.Connect(tilt_to_attitude.get_output_port(), attitude.get_input_port(1))
    return attitude


def _add_translational_channel(builder: DiagramBuilder, *, parameters: CueingParameters,
                               time_step: float, attitude: Adder) -> LinearSystem:
    """Step 4 of ``make_cueing_filter``: the gravity residual at the current attitude,
    scaled, limited, taken to the base frame and high-passed into the position offset.
    Returns the filter bank, whose output is the offset p (m)."""
    p, h = parameters, time_step
    g = p.gravity
    add = builder.AddNamedSystem
    residual_in = add("motion_and_attitude", Multiplexer([6, 3]))
    residual = add("gravity_residual", _gravity_residual_system(g))
    trans_scale = add("translational_scale", MatrixGain(np.diag(p.translational_scale)))
    trans_limit = add("translational_limit", Saturation(-np.array(p.translational_limit),
                                                        np.array(p.translational_limit)))
    rotate_in = add("force_and_attitude", Multiplexer([3, 3]))
    rotate = add("to_base_frame", _rotate_to_base_system())
    trans_filter = add("translational_filter", _discrete_bank(
        [(translational_filter_denominator(w, z, b), [[0.0, 1.0, 0.0]])
         for w, z, b in zip(p.translational_frequency, p.translational_damping,
                            p.translational_washout)], h))
    builder.ConnectInput("vehicle_motion", residual_in.get_input_port(0))
    builder.Connect(attitude.get_output_port(), residual_in.get_input_port(1))
    builder.Connect(residual_in.get_output_port(), residual.get_input_port())
    builder.Connect(residual.get_output_port(), trans_scale.get_input_port())
    builder.Connect(trans_scale.get_output_port(), trans_limit.get_input_port())
    builder.Connect(trans_limit.get_output_port(), rotate_in.get_input_port(0))
    builder.Connect(attitude.get_output_port(), rotate_in.get_input_port(1))
    builder.Connect(rotate_in.get_output_port(), rotate.get_input_port())
    builder.Connect(rotate.get_output_port(), trans_filter.get_input_port())
    return trans_filter


def _add_pose(builder: DiagramBuilder, *, home: np.ndarray, offset: LinearSystem,
              attitude: Adder) -> None:
    """Step 5 of ``make_cueing_filter``: the pose (home + offset, the attitude's quaternion)
    and the same pose in roll-pitch-yaw, exported as ``platform_pose`` and
    ``platform_pose_rpy``."""
    add = builder.AddNamedSystem
    offset_and_attitude = add("offset_and_attitude", Multiplexer([3, 3]))
    pose_rpy = add("pose_rpy", AffineSystem(
        A=np.zeros((0, 0)), B=np.zeros((0, 6)), f0=np.zeros(0), C=np.zeros((6, 0)),
        D=np.eye(6), y0=np.concatenate([home, np.zeros(3)])))
    position = add("position", AffineSystem(
        A=np.zeros((0, 0)), B=np.zeros((0, 3)), f0=np.zeros(0), C=np.zeros((3, 0)),
        D=np.eye(3), y0=home))
    quaternion = add("quaternion", _quaternion_system())
    pose = add("pose", Multiplexer([3, 4]))
    builder.Connect(offset.get_output_port(), offset_and_attitude.get_input_port(0))
    builder.Connect(attitude.get_output_port(), offset_and_attitude.get_input_port(1))
    builder.Connect(offset_and_attitude.get_output_port(), pose_rpy.get_input_port())
    builder.Connect(offset.get_output_port(), position.get_input_port())
    builder.Connect(attitude.get_output_port(), quaternion.get_input_port())
    builder.Connect(position.get_output_port(), pose.get_input_port(0))
    builder.Connect(quaternion.get_output_port(), pose.get_input_port(1))
    builder.ExportOutput(pose.get_output_port(), "platform_pose")
    builder.ExportOutput(pose_rpy.get_output_port(), "platform_pose_rpy")


def make_cueing_filter(parameters: CueingParameters | None = None, *, time_step: float,
                       home_position: np.ndarray | list[float]) -> Diagram:
    """The classical washout filter as a discrete-time Diagram of Drake primitives (period
    ``time_step``, the loop's; no Python runs per step): from the vehicle's motion at the head
    to the platform's pose in the base frame, absolute (``home_position`` + the cue's offset),
    for the IK → desired leg lengths → controller chain.

    .. pydrake_system::

        name: cueing_filter
        input_ports:
        - vehicle_motion
        output_ports:
        - platform_pose
        - platform_pose_rpy

    ``vehicle_motion`` is (fx, fy, fz, wx, wy, wz): specific force (m/s², fz = +g at rest) and
    angular velocity (rad/s) in the head frame. ``platform_pose`` is (x, y, z, qw, qx, qy, qz),
    p_BoPo_B and the unit quaternion of R_BP; ``platform_pose_rpy`` the same pose as (x, y, z,
    roll, pitch, yaw), R_BP = Rz(yaw) Ry(pitch) Rx(roll). The filter starts from rest (every
    state zero: the vehicle at rest, the platform at home, level).

    What is implemented, per step k (time t_k = k h; every filter is the zero-order-hold
    discretisation of its continuous transfer function, exact for the held inputs of the
    loop; k_t, L_t, ... are the ``parameters``):

    1. Rotational channel: ω_s = sat_{L_r}(k_r ω), per axis β_r = s / (s² + 2ζ_r ω_r s +
       ω_r²) ω_s (the 2nd-order high-pass s²/(...) integrated once), taking body rates as
       roll-pitch-yaw rates (small-angle: the rotational cue stays within a few degrees).
    2. Tilt coordination: f_lp = ω_l² / (s² + 2ζ_l ω_l s + ω_l²) (k_tilt f_x, k_tilt f_y);
       targets φ* = asin(sat(f_lp,y / g)), θ* = −asin(sat(f_lp,x / g)), the argument limited
       to ±sin(tilt_limit); the tilt (φ_t, θ_t) follows its target at most ``tilt_rate_limit``
       fast: x[k+1] = x[k] + sat_{r h}(target[k] − x[k]).
    3. Attitude β = (φ_r + φ_t, θ_r + θ_t, ψ_r) (the states of 1 and 2 at t_k).
    4. Translational channel, with gravity: e = f − g R(β)ᵀ e_z, the specific force the
       platform's current attitude does not already give through gravity; d = sat_{L_t}(k_t
       e); a = R(β) d, the acceleration in the base frame; per axis the position offset
       p = s / ((s² + 2ζ_t ω_t s + ω_t²)(s + ω_b)) a: the high-pass s³/(...) (2nd order,
       then the 1st-order washout) integrated twice, so a sustained acceleration leaves no
       offset (the final value of s · p for a step is zero).
    5. Pose: p_BoPo_B = home_position + p, R_BP = R(β).

    Against Reid & Nahon's classical algorithm: with unit scale, a = R(β) e is their a_I =
    L_IS f + g (the specific force taken to the inertial frame through the simulator's
    attitude, gravity added). With a scale, they scale f before that transformation (one
    scaled f feeding the translational and the tilt channels); here the translational scale
    and limit act on the residual e, so that the tilt channel keeps its own gain (1: a
    sustained force is rendered at full size by the tilt), the translational channel renders
    only what the tilt does not (yet) give, and a vehicle at rest gives e = 0 whatever the
    scale. Their Euler-rate transformation of the body rates is left out (small angles).
    The nonlinear pieces (the gravity residual, the rotation to the base frame, asin, the
    quaternion) are ``SymbolicVectorSystem`` systems, evaluated in C++ like the primitives.

    So in a sustained specific force the tilt gives it through gravity and e → 0: the
    translational channel renders only what the tilt does not (yet) give, and in a
    coordinated turn (f along the head's z axis, f = (0, 0, g/cos φ)) there is neither a
    lateral input nor a roll: the platform heaves and then washes out.
    """
    p = parameters if parameters is not None else CueingParameters()
    h = _check_time_step(time_step)
    home = _check_home(home_position)
    builder = DiagramBuilder()
    rotational = _add_rotational_channel(builder, parameters=p, time_step=h)
    tilt = _add_tilt_channel(builder, parameters=p, time_step=h)
    attitude = _add_attitude(builder, rotational=rotational, tilt=tilt)
    offset = _add_translational_channel(builder, parameters=p, time_step=h, attitude=attitude)
    _add_pose(builder, home=home, offset=offset, attitude=attitude)
    diagram = builder.Build()
    diagram.set_name("cueing_filter")
    return diagram


@dataclasses.dataclass
class CueingRun:
    """The filter's output at every step t_k = k h of a run: pose (N, 7: p, quaternion
    w-x-y-z) and pose_rpy (N, 6: p, roll, pitch, yaw), with the input it was given (N, 6)."""

    time: np.ndarray
    vehicle_motion: np.ndarray
    pose: np.ndarray
    pose_rpy: np.ndarray

    @property
    def position(self) -> np.ndarray:
        return self.pose[:, :3]

    @property
    def quaternion(self) -> np.ndarray:
        return self.pose[:, 3:]


def simulate_cueing(time: np.ndarray, vehicle_motion: np.ndarray,
                    parameters: CueingParameters | None = None, *, time_step: float,
                    home_position: np.ndarray | list[float]) -> CueingRun:
    """Runs the filter alone (Drake's Simulator) on a sampled vehicle motion: ``time`` (N,)
    from 0 on the grid k·``time_step`` (``gsp_drake.cueing.motion_csv.resample`` gives it) and
    ``vehicle_motion`` (N, 6). The input reaches the filter through a first-order hold of the
    samples, so at every step the filter reads the sample of that step."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    h = _check_time_step(time_step)
    time = np.asarray(time, dtype=float)
    samples = np.asarray(vehicle_motion, dtype=float)
    if time.ndim != 1 or len(time) < 2 or samples.shape != (len(time), 6):
        raise ValueError(f"time (N,) and vehicle_motion (N, 6) with N >= 2, got "
                         f"{time.shape} and {samples.shape}")
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(samples))):
        raise ValueError("time and vehicle_motion must be finite (got NaN or inf)")
    grid = np.arange(len(time)) * h
    if not np.allclose(time, grid, rtol=0.0, atol=1e-9 * max(1.0, grid[-1])):
        raise ValueError(f"time must be the grid k * time_step from 0 (time_step = {h:g} s), "
                         f"got {time[0]:g} ... {time[-1]:g} s over {len(time)} samples")
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("vehicle_motion_samples", TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(grid, samples.T)))
    cueing = builder.AddSystem(make_cueing_filter(parameters, time_step=h,
                                                  home_position=home_position))
    builder.Connect(source.get_output_port(), cueing.GetInputPort("vehicle_motion"))
    pose_log = LogVectorOutput(cueing.GetOutputPort("platform_pose"), builder, h)
    rpy_log = LogVectorOutput(cueing.GetOutputPort("platform_pose_rpy"), builder, h)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(grid[-1])
    context = simulator.get_context()
    pose = pose_log.FindLog(context)
    rpy = rpy_log.FindLog(context)
    return CueingRun(time=grid, vehicle_motion=samples,
                     pose=_on_grid(pose, grid), pose_rpy=_on_grid(rpy, grid))


def _on_grid(log: VectorLog, grid: np.ndarray) -> np.ndarray:
    """The log's samples, one per step at t_k (checked: a missing or extra step is a bug)."""
    times, data = log.sample_times(), log.data().T
    if len(times) != len(grid) or not np.allclose(times, grid, rtol=0.0,
                                                  atol=1e-9 * max(1.0, grid[-1])):
        raise RuntimeError(f"the cueing log has {len(times)} samples for {len(grid)} steps")
    return data
