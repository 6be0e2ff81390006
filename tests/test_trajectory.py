"""Tests of cartesio_cli.interface.trajectory with the real Ruckig and Pinocchio."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import pytest

from cartesio_cli.interface.trajectory import (
    MotionLimits,
    OnlinePoseFilter,
    WaypointTrajectory,
)

Vector = npt.NDArray[np.float64]

DT = 0.001
TILTED_AXIS = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
LIMITS = MotionLimits(
    max_linear_velocity=0.5,
    max_linear_acceleration=4.0,
    max_linear_jerk=60.0,
    max_angular_velocity=0.8,
    max_angular_acceleration=5.0,
    max_angular_jerk=50.0,
)
START = pin.SE3(pin.exp3(np.array([0.2, -0.1, 0.3])), np.array([0.4, 0.1, 0.6]))


def rotated(pose: pin.SE3, rotation_vector: Vector, offset: Vector | None = None) -> pin.SE3:
    """``pose`` rotated by ``rotation_vector`` (world frame) and translated by ``offset``."""
    translation = pose.translation + (np.zeros(3) if offset is None else offset)
    return pin.SE3(pin.exp3(rotation_vector) @ pose.rotation, translation)


def run(filt: OnlinePoseFilter, ticks: int) -> list[pin.SE3]:
    """Poses of ``ticks`` steps of ``filt``."""
    return [filt.step() for _ in range(ticks)]


def run_until_settled(filt: OnlinePoseFilter, max_ticks: int = 10_000) -> list[pin.SE3]:
    """Step ``filt`` until it settles (fails after ``max_ticks``)."""
    poses = []
    for _ in range(max_ticks):
        poses.append(filt.step())
        if filt.is_settled():
            return poses
    pytest.fail(f"the filter did not settle within {max_ticks} ticks")


def pose_error(a: pin.SE3, b: pin.SE3) -> tuple[float, float]:
    """Translation [m] and rotation [rad] distances."""
    distance = float(np.linalg.norm(a.translation - b.translation))
    return distance, float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))


def tick_twists(poses: list[pin.SE3], dt: float = DT) -> Vector:
    """Finite-difference world twists between consecutive poses, shape (N - 1, 6)."""
    return np.array(
        [
            np.concatenate((b.translation - a.translation, pin.log3(b.rotation @ a.rotation.T)))
            / dt
            for a, b in zip(poses[:-1], poses[1:], strict=True)
        ]
    )


def derivative_peaks(poses: list[pin.SE3]) -> dict[str, float]:
    """Largest absolute finite-difference velocity/acceleration/jerk component per kind."""
    velocity = tick_twists(poses)
    acceleration = np.diff(velocity, axis=0) / DT
    jerk = np.diff(acceleration, axis=0) / DT
    peaks = {}
    for name, values in (("velocity", velocity), ("acceleration", acceleration), ("jerk", jerk)):
        peaks[f"max_linear_{name}"] = float(np.abs(values[:, :3]).max())
        peaks[f"max_angular_{name}"] = float(np.abs(values[:, 3:]).max())
    return peaks


def assert_within_limits(poses: list[pin.SE3], limits: MotionLimits) -> dict[str, float]:
    """Every finite-difference peak within 1 % (+ rounding) of its limit; returns the peaks."""
    epsilon = {"velocity": 1e-9, "acceleration": 1e-6, "jerk": 1e-3}
    peaks = derivative_peaks(poses)
    for name, peak in peaks.items():
        limit = getattr(limits, name)
        assert peak <= 1.01 * limit + epsilon[name.rsplit("_", 1)[1]], (name, peak, limit)
    return peaks


# --------------------------------------------------------------------------- MotionLimits


@pytest.mark.parametrize("name", [f.name for f in fields(MotionLimits)])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_limits_validate_names_the_field(name: str, bad: float) -> None:
    limits = MotionLimits(**{name: bad})
    with pytest.raises(ValueError, match=name):
        limits.validate()
    with pytest.raises(ValueError, match=name):
        OnlinePoseFilter(DT, limits, START)


def test_default_limits_are_valid() -> None:
    MotionLimits().validate()
    assert MotionLimits().max_linear_jerk == 100.0


# --------------------------------------------------------------------------- OnlinePoseFilter


# Linear limits proportional to the angular ones: Ruckig can always phase-synchronise a move
# from rest, so the rotation keeps a fixed axis (here the translation is the slowest part).
SLOW_LINEAR = MotionLimits(0.15, 0.9375, 9.375, 0.8, 5.0, 50.0)


@pytest.mark.parametrize(("limits", "slowest"), [(LIMITS, "angular"), (SLOW_LINEAR, "linear")])
def test_step_response_respects_limits_and_settles(limits: MotionLimits, slowest: str) -> None:
    filt = OnlinePoseFilter(DT, limits, START)
    target = rotated(START, 1.0 * TILTED_AXIS, np.array([0.1, -0.2, 0.2]))
    filt.set_target(target)
    assert not filt.is_settled()
    poses = [START, START, START, *run_until_settled(filt), *run(filt, 50)]

    peaks = assert_within_limits(poses, limits)
    for kind in ("velocity", "acceleration", "jerk"):  # the slowest part reaches its limits
        name = f"max_{slowest}_{kind}"
        assert peaks[name] >= 0.95 * getattr(limits, name), (name, peaks[name])
    distance, angle = pose_error(filt.pose(), target)
    assert distance < 1e-6 and angle < 1e-6
    assert filt.is_settled()
    assert np.allclose(filt.velocity(), 0.0, atol=1e-9)
    assert np.allclose(filt.acceleration(), 0.0, atol=1e-6)


def test_velocity_and_acceleration_match_the_poses() -> None:
    filt = OnlinePoseFilter(DT, LIMITS, START)
    filt.set_target(rotated(START, 1.2 * TILTED_AXIS, np.array([0.3, 0.0, -0.1])))
    poses, twists, accelerations = [], [], []
    for tick in range(1200):
        if tick == 400:  # a curved rotation from here on
            filt.set_target(rotated(START, np.array([-0.9, 0.6, 0.3]), np.array([0.1, 0.2, 0.0])))
        poses.append(filt.step())
        twists.append(filt.velocity())
        accelerations.append(filt.acceleration())
    central = (tick_twists(poses[:-1]) + tick_twists(poses[1:])) / 2  # centred at ticks 1..N-2
    assert np.abs(central - np.array(twists[1:-1])).max() < 1e-4
    rate = (np.array(twists[2:]) - np.array(twists[:-2])) / (2 * DT)
    assert np.abs(rate - np.array(accelerations[1:-1])).max() < LIMITS.max_linear_jerk * DT
    assert np.abs(np.array(twists)[:, 3:]).max() > 0.5  # the rotation part was exercised


def test_new_target_mid_motion_is_smooth() -> None:
    filt = OnlinePoseFilter(DT, LIMITS, START)
    filt.set_target(rotated(START, 0.8 * TILTED_AXIS, np.array([0.3, 0.1, 0.0])))
    twists = []
    for _ in range(300):
        filt.step()
        twists.append(filt.velocity())
    assert np.linalg.norm(twists[-1]) > 0.3  # really mid-motion
    target = rotated(START, np.array([-0.6, 0.4, 0.2]), np.array([-0.1, 0.3, 0.2]))
    filt.set_target(target)
    for _ in range(4000):
        filt.step()
        twists.append(filt.velocity())
        if filt.is_settled():
            break

    jumps = np.abs(np.diff(np.array(twists), axis=0))
    assert jumps[:, :3].max() <= LIMITS.max_linear_acceleration * DT * 1.01
    assert jumps[:, 3:].max() <= LIMITS.max_angular_acceleration * DT * 1.01
    assert filt.is_settled()
    distance, angle = pose_error(filt.pose(), target)
    assert distance < 1e-6 and angle < 1e-6


def test_rotation_takes_the_short_way() -> None:
    filt = OnlinePoseFilter(DT, MotionLimits(), START)
    for degrees, expected in ((170, 170), (-170, 20)):  # -170 deg is 20 deg away from +170
        target = rotated(START, math.radians(degrees) * TILTED_AXIS)
        filt.set_target(target)
        poses = [filt.pose(), *run_until_settled(filt)]
        rotated_angle = sum(np.linalg.norm(twist[3:]) * DT for twist in tick_twists(poses))
        assert rotated_angle == pytest.approx(math.radians(expected), abs=math.radians(0.1))
        assert pose_error(filt.pose(), target)[1] < 1e-6


def test_brake_stops_within_limits_and_holds() -> None:
    limits = MotionLimits()
    filt = OnlinePoseFilter(DT, limits, START)
    filt.set_target(rotated(START, np.array([0.0, 0.0, 2.5]), np.array([2.0, 0.0, 0.0])))
    before = run(filt, 600)
    cruising = filt.velocity()  # the rotation is the slowest part, the translation follows it
    assert cruising[5] == pytest.approx(limits.max_angular_velocity, rel=1e-6)
    assert cruising[0] == pytest.approx(0.8 * limits.max_linear_velocity, rel=1e-3)
    assert np.abs(filt.acceleration()).max() < 1e-6

    filt.brake()
    stopping = run_until_settled(filt, max_ticks=210)  # time-optimal: v/a + a/j = 0.2 s
    holding = run(filt, 200)
    speeds = tick_twists(before[-1:] + stopping)
    assert np.all(speeds[:, 0] >= -1e-12) and np.all(speeds[:, 5] >= -1e-12)  # no way back
    assert_within_limits(before[-5:] + stopping + holding, limits)
    assert np.allclose(filt.velocity(), 0.0, atol=1e-12)
    for pose in holding:
        assert pose_error(pose, holding[0]) <= (0.0, 1e-12)
    assert holding[0].translation[0] < START.translation[0] + 1.0  # stopped, not at target


def test_velocity_control_keeps_the_world_twist() -> None:
    limits = MotionLimits()
    filt = OnlinePoseFilter(DT, limits, START)
    command = np.array([0.2, 0.0, -0.1, *(0.8 * TILTED_AXIS)])
    filt.set_target_velocity(command)
    twists = [filt.velocity()]
    for _ in range(5000):  # 4 rad about the axis: the rotation vector wraps past pi
        filt.step()
        twists.append(filt.velocity())
    assert filt.is_settled()
    assert np.abs(twists[-1] - command).max() < 1e-9
    assert np.abs(np.diff(twists, axis=0)).max() <= limits.max_linear_acceleration * DT * 1.01
    poses = run(filt, 3)
    assert np.abs(tick_twists(poses) - command).max() < 1e-9  # the world axis stays fixed

    filt.set_target_velocity(np.full(6, 5.0))  # clipped to the velocity limits
    run(filt, 1000)
    assert np.allclose(filt.velocity(), 1.0, atol=1e-9)


def test_reset_with_a_twist_then_brake() -> None:
    limits = MotionLimits()
    filt = OnlinePoseFilter(DT, limits, START)
    twist = np.array([0.5, -0.3, 0.0, 0.2, 0.0, -0.4])
    filt.reset(START, twist)
    assert not filt.is_settled()
    assert np.array_equal(filt.velocity(), twist)
    filt.brake()
    poses = [rotated(START, -twist[3:] * DT, -twist[:3] * DT), START, *run_until_settled(filt)]
    assert_within_limits([*poses, *run(filt, 20)], limits)
    assert np.allclose(filt.velocity(), 0.0, atol=1e-12)


def test_set_limits_and_reset() -> None:
    filt = OnlinePoseFilter(DT, MotionLimits(), START)
    filt.set_target(rotated(START, np.zeros(3), np.array([2.0, 0.0, 0.0])))
    run(filt, 500)
    filt.set_limits(MotionLimits(max_linear_velocity=0.2))
    run(filt, 500)
    assert abs(filt.velocity()[0]) <= 0.2 + 1e-9
    assert filt.limits.max_linear_velocity == 0.2

    pose = rotated(START, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.5]))
    filt.reset(pose)
    assert filt.is_settled()
    assert np.all(filt.velocity() == 0.0)
    assert pose_error(filt.step(), pose) == pytest.approx((0.0, 0.0), abs=1e-12)


# --------------------------------------------------------------------------- WaypointTrajectory

START_TIME = 10.0
WAYPOINTS = [
    (1.0, rotated(START, np.array([0.3, 0.1, 0.2]), np.array([0.2, 0.1, 0.1]))),
    (2.0, rotated(START, np.array([0.6, 0.3, 0.5]), np.array([0.4, 0.3, 0.2]))),
    (3.5, rotated(START, np.array([0.9, 0.2, 0.9]), np.array([0.5, 0.4, 0.0]))),
]


def test_waypoints_are_reached_on_time() -> None:
    trajectory = WaypointTrajectory(WAYPOINTS, START, START_TIME)
    assert trajectory.end_time == START_TIME + 3.5
    for index, (time, waypoint) in enumerate(WAYPOINTS):
        t = START_TIME + time
        assert trajectory.segment_index(t - DT) == index
        distance, angle = pose_error(trajectory.sample(t)[0], waypoint)
        assert distance < 1e-9 and angle < 1e-9
        for near in (t - DT, t + DT):
            distance, angle = pose_error(trajectory.sample(near)[0], waypoint)
            assert distance < 1e-3 and angle < 1e-3


def test_waypoint_velocity_is_continuous_and_zero_at_the_end() -> None:
    trajectory = WaypointTrajectory(WAYPOINTS, START, START_TIME)
    eps = 1e-6
    for time, _ in WAYPOINTS[:-1]:
        t = START_TIME + time
        before, after = trajectory.sample(t - eps)[1], trajectory.sample(t + eps)[1]
        assert np.abs(after - before).max() < 1e-5  # 2 eps |acceleration| if continuous
        assert np.linalg.norm(before[:3]) > 0.05 and np.linalg.norm(before[3:]) > 0.05
        # Acceleration is continuous too: one-sided slopes of the twist agree.
        slope_before = (before - trajectory.sample(t - 2 * eps)[1]) / eps
        slope_after = (trajectory.sample(t + 2 * eps)[1] - after) / eps
        assert np.abs(slope_after - slope_before).max() < 2e-4
    end = trajectory.end_time
    assert np.abs(trajectory.sample(end - eps)[1]).max() < 1e-6
    assert np.all(trajectory.sample(end)[1] == 0.0)
    last, twist = trajectory.sample(end + 5.0)
    assert last.isApprox(WAYPOINTS[-1][1], 1e-12) and np.all(twist == 0.0)
    first, twist = trajectory.sample(START_TIME - 1.0)
    assert first.isApprox(START, 1e-12) and np.all(twist == 0.0)


def test_waypoint_twist_matches_the_poses() -> None:
    trajectory = WaypointTrajectory(WAYPOINTS, START, START_TIME)
    h = 1e-6
    for t in np.linspace(START_TIME + 0.01, trajectory.end_time - 0.01, 97):
        pose_before, pose_after = trajectory.sample(t - h)[0], trajectory.sample(t + h)[0]
        central = tick_twists([pose_before, pose_after], dt=2 * h)[0]
        assert np.abs(central - trajectory.sample(t)[1]).max() < 1e-6


def test_stop_at_waypoints() -> None:
    trajectory = WaypointTrajectory(WAYPOINTS, START, START_TIME, stop_at_waypoints=True)
    for time, waypoint in WAYPOINTS:
        pose, twist = trajectory.sample(START_TIME + time)
        assert pose_error(pose, waypoint) < (1e-9, 1e-9)
        assert np.abs(twist).max() < 1e-9
    assert np.linalg.norm(trajectory.sample(START_TIME + 1.5)[1]) > 0.05


@pytest.mark.parametrize(
    ("times", "index"),
    [((0.0, 1.0, 2.0), 0), ((-1.0, 1.0, 2.0), 0), ((1.0, 1.0, 2.0), 1), ((1.0, 2.0, 1.5), 2)],
)
def test_bad_waypoint_times_name_the_index(times: tuple[float, ...], index: int) -> None:
    waypoints = [(t, pose) for t, (_, pose) in zip(times, WAYPOINTS, strict=True)]
    with pytest.raises(ValueError, match=f"waypoint {index}:"):
        WaypointTrajectory(waypoints, START, START_TIME)


def test_non_finite_time_and_empty_waypoints_are_rejected() -> None:
    with pytest.raises(ValueError, match="waypoint 1:"):
        WaypointTrajectory([(1.0, START), (math.nan, START)], START, START_TIME)
    with pytest.raises(ValueError, match="at least one waypoint"):
        WaypointTrajectory([], START, START_TIME)


def test_check_limits_reports_violations() -> None:
    assert WaypointTrajectory(WAYPOINTS, START, START_TIME, MotionLimits()).check_limits() == []
    tight = MotionLimits(max_linear_velocity=0.1, max_angular_acceleration=0.2)
    violations = WaypointTrajectory(WAYPOINTS, START, START_TIME, tight).check_limits()
    assert sorted(v.limit_name for v in violations) == [
        "max_angular_acceleration",
        "max_linear_velocity",
    ]
    for violation in violations:
        assert violation.peak > violation.limit
        assert START_TIME <= violation.time <= START_TIME + 3.5
        assert violation.limit_name in str(violation)
    with pytest.raises(ValueError, match="limits"):
        WaypointTrajectory(WAYPOINTS, START, START_TIME).check_limits()


def test_limit_check_derivatives_match_the_sampled_trajectory() -> None:
    """check_limits evaluates whole segments at once: same twists and accelerations as
    sample() and a finite difference of it, at every checked time."""
    trajectory = WaypointTrajectory(WAYPOINTS, START, START_TIME, MotionLimits())
    h = 1e-6
    for segment in trajectory._segments:
        times, (v, w, a, alpha) = trajectory._segment_derivatives(segment, 50)
        for k in range(1, len(times) - 1):  # the knots belong to either segment
            t = float(times[k])
            twist = trajectory.sample(t)[1]
            np.testing.assert_allclose(np.r_[v[k], w[k]], twist, atol=1e-9)
            slope = (trajectory.sample(t + h)[1] - trajectory.sample(t - h)[1]) / (2 * h)
            np.testing.assert_allclose(np.r_[a[k], alpha[k]], slope, atol=2e-4)
