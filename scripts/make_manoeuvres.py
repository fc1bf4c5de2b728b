"""Writes the shipped manoeuvres, gsp_drake/cueing/manoeuvres/*.csv, from documented vehicle
motions (``python scripts/make_manoeuvres.py [--out DIR]``; a test checks the files are not
stale).

Each manoeuvre is a rigid vehicle's motion in the world frame W (z up, flat ground): the
acceleration of the driver's head a_W(t) and the head's attitude as roll-pitch-yaw (φ, θ, ψ)
with R_WH = Rz(ψ) Ry(θ) Rx(φ), all in closed form. What the driver's vestibular system
receives, in the head frame H (x forward, y left, z up), is

    f = R_WHᵀ (a_W − g_W) = R_WHᵀ (a_W + g e_z)       (specific force; at rest (0, 0, +g))
    ω = (φ̇ − ψ̇ sin θ,  θ̇ cos φ + ψ̇ cos θ sin φ,  −θ̇ sin φ + ψ̇ cos θ cos φ)   (body rates)

sampled at 100 Hz (a vehicle model's usual output rate; the cueing filter resamples to its
loop). Every onset and release is a quintic smoothstep (continuous jerk), as a driver's or a
pilot's inputs are. The motions:

- braking_stop: a car at 50 km/h brakes to rest at 6 m/s² (a firm stop; an emergency stop on
  dry asphalt reaches ~9): the deceleration builds over 0.3 s, holds, and is released over
  0.2 s exactly as the car comes to rest; level road, no body pitch; 12 s.
- double_lane_change: a car at a constant 80 km/h through the ISO 3888-1 double lane-change
  track (sections of 15 m entry lane, 30 m transition, 25 m offset lane 3.5 m to the left,
  25 m transition, 15 m exit lane): the path joins the lane centres by minimum-jerk (quintic)
  curves from the middle of one lane section to the middle of the next (50 m and 45 m long),
  which peaks at 4.0 and 4.9 m/s² lateral; heading along the path (no side slip, no body
  roll); 10 s.
- sustained_turn: an aircraft's coordinated level turn to the left, standard rate (3 °/s) at
  120 kn (61.7 m/s) true airspeed, bank φ = atan(V Ω / g) = 18.3°: roll-in over 3 s, 20 s in
  the turn (60° of heading), roll-out over 3 s; coordinated throughout (Ω = g tan φ / V at
  each instant, no side slip), so the specific force stays on the head's z axis,
  f = (0, 0, g / cos φ), while the body rates carry the turn, (φ̇, Ω sin φ, Ω cos φ); 32 s.
- takeoff_roll: an aircraft's take-off roll on a level runway: brakes released at 1 s, thrust
  builds over 1 s to 2.5 m/s², which holds for 20 s (to 50 m/s, about a light jet's rotation
  speed); the file ends 1 s later, still accelerating; 23 s.
- bumpy_road: a car at a constant 54 km/h on a rough road: body heave and pitch as sums of
  sines at the car body's bounce (1.2 Hz, 12 mm) and pitch (1.8 Hz, 0.6°) modes, a 3.1 Hz
  heave (4 mm) and a 4.3 Hz pitch (0.2°) from the road, and the wheel-hop band (10.5 Hz,
  0.5 mm), faded in and out over 1 s; 12 s.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from gsp_drake.cueing.motion_csv import (
    MANOEUVRES,
    VehicleMotion,
    manoeuvre_dir,
    motion_csv_text,
    write_motion_csv,
)

GRAVITY = 9.81
RATE_HZ = 100.0


def smoothstep(t, start, duration):
    """Quintic 10u³ − 15u⁴ + 6u⁵ from 0 (t ≤ start) to 1 (t ≥ start + duration), with its
    first and second time derivatives."""
    u = np.clip((np.asarray(t, float) - start) / duration, 0.0, 1.0)
    value = u ** 3 * (10 - 15 * u + 6 * u ** 2)
    first = 30 * u ** 2 * (1 - u) ** 2 / duration
    second = 60 * u * (1 - u) * (1 - 2 * u) / duration ** 2
    return value, first, second


def rotation(roll, pitch, yaw):
    """R_WH = Rz(yaw) Ry(pitch) Rx(roll), (N, 3, 3)."""
    cf, sf = np.cos(roll), np.sin(roll)
    ct, st = np.cos(pitch), np.sin(pitch)
    cp, sp = np.cos(yaw), np.sin(yaw)
    return np.stack([
        np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], -1),
        np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], -1),
        np.stack([-st, ct * sf, ct * cf], -1)], -2)


def head_motion(time, acceleration, rpy, rpy_rates) -> VehicleMotion:
    """The specific force and body rates at the head (head frame) of a head moving with
    ``acceleration`` a_W (N, 3) and attitude ``rpy`` (N, 3), rates ``rpy_rates`` (N, 3)."""
    roll, pitch, yaw = np.asarray(rpy, float).T
    droll, dpitch, dyaw = np.asarray(rpy_rates, float).T
    R = rotation(roll, pitch, yaw)
    specific_force = np.einsum("nji,nj->ni", R, np.asarray(acceleration, float)
                               + np.array([0.0, 0.0, GRAVITY]))
    angular_velocity = np.column_stack([
        droll - dyaw * np.sin(pitch),
        dpitch * np.cos(roll) + dyaw * np.cos(pitch) * np.sin(roll),
        -dpitch * np.sin(roll) + dyaw * np.cos(pitch) * np.cos(roll)])
    return VehicleMotion(time=np.asarray(time, float), specific_force=specific_force,
                         angular_velocity=angular_velocity)


def _grid(duration):
    return np.arange(int(round(duration * RATE_HZ)) + 1) / RATE_HZ


def braking_stop() -> VehicleMotion:
    speed, deceleration, onset, release, start = 50 / 3.6, 6.0, 0.3, 0.2, 1.0
    # Area of the profile = the speed lost: deceleration · (hold + onset/2 + release/2).
    hold = speed / deceleration - 0.5 * (onset + release)
    t = _grid(12.0)
    build, _, _ = smoothstep(t, start, onset)
    ease, _, _ = smoothstep(t, start + onset + hold, release)
    a = -deceleration * (build - ease)
    zeros = np.zeros_like(t)
    return head_motion(t, np.column_stack([a, zeros, zeros]), np.zeros((len(t), 3)),
                       np.zeros((len(t), 3)))


def _quintic_shift(x, start, length, offset):
    """A lateral offset y(x) of a minimum-jerk lane shift, with dy/dx and d²y/dx²."""
    value, first, second = smoothstep(x, start, length)
    return offset * value, offset * first, offset * second


def double_lane_change() -> VehicleMotion:
    speed = 80 / 3.6
    offset = 3.5
    entry = speed * 1.0  # 1 s of straight road before the track
    sections = np.array([15.0, 30.0, 25.0, 25.0, 15.0])
    edges = entry + np.concatenate([[0.0], np.cumsum(sections)])
    out_start, out_end = edges[0] + 7.5, edges[2] + 12.5
    back_start, back_end = edges[2] + 12.5, edges[4] + 7.5

    def path(x):
        y1, d1, s1 = _quintic_shift(x, out_start, out_end - out_start, offset)
        y2, d2, s2 = _quintic_shift(x, back_start, back_end - back_start, -offset)
        return y1 + y2, d1 + d2, s1 + s2

    t = _grid(10.0)
    # The car covers arc length s = v t; x(s) by inverting s(x) = ∫ sqrt(1 + y'²) dx.
    x_fine = np.linspace(0.0, speed * t[-1] * 1.05, 200001)
    _, slope_fine, _ = path(x_fine)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (np.sqrt(1 + slope_fine[1:] ** 2)
                                                  + np.sqrt(1 + slope_fine[:-1] ** 2))
                                           * np.diff(x_fine))])
    x = np.interp(speed * t, arc, x_fine)
    _, slope, curvature_y = path(x)
    heading = np.arctan(slope)
    curvature = curvature_y / (1 + slope ** 2) ** 1.5
    normal = np.column_stack([-np.sin(heading), np.cos(heading), np.zeros_like(t)])
    acceleration = speed ** 2 * curvature[:, None] * normal  # constant speed along the path
    zeros = np.zeros_like(t)
    return head_motion(t, acceleration, np.column_stack([zeros, zeros, heading]),
                       np.column_stack([zeros, zeros, speed * curvature]))


def sustained_turn() -> VehicleMotion:
    airspeed = 120 * 0.514444  # 120 kn
    rate = np.radians(3.0)  # standard-rate turn
    bank = np.arctan(airspeed * rate / GRAVITY)
    t = _grid(32.0)
    roll_in, droll_in, _ = smoothstep(t, 1.0, 3.0)
    roll_out, droll_out, _ = smoothstep(t, 24.0, 3.0)
    roll = -bank * (roll_in - roll_out)  # a left turn: left wing down (negative roll, y left)
    droll = -bank * (droll_in - droll_out)
    turn_rate = -GRAVITY * np.tan(roll) / airspeed  # coordinated at every instant
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (turn_rate[1:] + turn_rate[:-1])
                                           * np.diff(t))])
    acceleration = airspeed * turn_rate[:, None] * np.column_stack(
        [-np.sin(yaw), np.cos(yaw), np.zeros_like(t)])
    zeros = np.zeros_like(t)
    return head_motion(t, acceleration, np.column_stack([roll, zeros, yaw]),
                       np.column_stack([droll, zeros, turn_rate]))


def takeoff_roll() -> VehicleMotion:
    t = _grid(23.0)
    thrust, _, _ = smoothstep(t, 1.0, 1.0)
    a = 2.5 * thrust
    zeros = np.zeros_like(t)
    return head_motion(t, np.column_stack([a, zeros, zeros]), np.zeros((len(t), 3)),
                       np.zeros((len(t), 3)))


# (frequency Hz, amplitude, phase rad) of the heave (m) and the pitch (rad).
BUMPY_HEAVE = ((1.2, 0.012, 0.0), (3.1, 0.004, 1.1), (10.5, 0.0005, 2.3))
BUMPY_PITCH = ((1.8, np.radians(0.6), 0.4), (4.3, np.radians(0.2), 2.0))


def _sines(t, components):
    value, first, second = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    for frequency, amplitude, phase in components:
        w = 2 * np.pi * frequency
        value += amplitude * np.sin(w * t + phase)
        first += amplitude * w * np.cos(w * t + phase)
        second -= amplitude * w * w * np.sin(w * t + phase)
    return value, first, second


def _faded(t, components, duration):
    """Sines times a window rising over 1 s from 1 s and falling over 1 s before the end,
    with the product rule's derivatives."""
    s, ds, dds = _sines(t, components)
    up, dup, ddup = smoothstep(t, 1.0, 1.0)
    down, ddown, dddown = smoothstep(t, duration - 2.0, 1.0)
    w, dw, ddw = up - down, dup - ddown, ddup - dddown
    return w * s, dw * s + w * ds, ddw * s + 2 * dw * ds + w * dds


def bumpy_road() -> VehicleMotion:
    duration = 12.0
    t = _grid(duration)
    _, _, heave_acceleration = _faded(t, BUMPY_HEAVE, duration)
    pitch, pitch_rate, _ = _faded(t, BUMPY_PITCH, duration)
    zeros = np.zeros_like(t)
    return head_motion(t, np.column_stack([zeros, zeros, heave_acceleration]),
                       np.column_stack([zeros, pitch, zeros]),
                       np.column_stack([zeros, pitch_rate, zeros]))


GENERATORS = {"braking_stop": braking_stop, "double_lane_change": double_lane_change,
              "sustained_turn": sustained_turn, "takeoff_roll": takeoff_roll,
              "bumpy_road": bumpy_road}
assert tuple(GENERATORS) == MANOEUVRES


def manoeuvre_texts():
    """{name: CSV text} of every shipped manoeuvre, as this script writes them."""
    return {name: motion_csv_text(make()) for name, make in GENERATORS.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder (default: the package's gsp_drake/cueing/manoeuvres)")
    args = parser.parse_args(argv)
    out = args.out or manoeuvre_dir()
    out.mkdir(parents=True, exist_ok=True)
    for name, make in GENERATORS.items():
        motion = make()
        path = write_motion_csv(out / f"{name}.csv", motion)
        f, w = motion.specific_force, motion.angular_velocity
        print(f"{path}: {motion.duration:.0f} s, |f - g e_z| <= "
              f"{np.max(np.abs(f - [0, 0, GRAVITY])):.2f} m/s², |w| <= "
              f"{np.max(np.abs(w)):.3f} rad/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
