"""6-DOF rig physics: free fall, torque-free rotation, a held platform, slider equilibrium."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rcdpr_ros.core import spatial_statics as ss
from rcdpr_ros.core.allocation import TensionAllocator
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.spatial import spatial_robot_from_dict, spatial_robot_to_dict
from rcdpr_ros.core.spatial_sim import (SpatialSimParameters, initial_state, mechanical_energy, step)


def _undamped(robot, inertia=None):
    raw = spatial_robot_to_dict(robot)
    raw['platform']['linear_damping'] = raw['platform']['angular_damping'] = 0.0
    if inertia is not None:
        raw['platform']['inertia'] = inertia
    return spatial_robot_from_dict(raw, 'undamped')


def test_free_fall_follows_gravity_and_keeps_energy():
    robot = _undamped(load_robot('ipanema_8'))
    state = initial_state(robot)
    e0 = mechanical_energy(robot, state)
    params = SpatialSimParameters(dt=1e-3, winch_time_constant=0.0)
    for _ in range(300):
        state = step(robot, state, np.zeros(8), params=params)
    t = state.time
    assert t == pytest.approx(0.3)
    np.testing.assert_allclose(state.velocity, [0, 0, -9.81 * t], atol=1e-9)
    # symplectic Euler: z = -g t (t + dt) / 2
    assert state.cog[2] == pytest.approx(1.0 - 9.81 * t * (t + 1e-3) / 2, abs=1e-9)
    assert abs(mechanical_energy(robot, state) - e0) < 1e-2 * 10 * 9.81 * 0.45


def test_torque_free_rotation_conserves_momentum_and_energy():
    robot = _undamped(load_robot('ipanema_8'), inertia=[0.05, 0.1, 0.2])
    state = dataclasses.replace(initial_state(robot), omega=np.array([0.3, 2.0, 0.1]))
    params = SpatialSimParameters(dt=1e-3, winch_time_constant=0.0)
    grav_free = dataclasses.replace(robot, gravity=np.zeros(3))
    momentum0 = state.rotation @ robot.platform.inertia @ state.rotation.T @ state.omega
    e0 = mechanical_energy(grav_free, state)
    for _ in range(2000):
        state = step(grav_free, state, np.zeros(8), params=params)
    momentum = state.rotation @ robot.platform.inertia @ state.rotation.T @ state.omega
    np.testing.assert_allclose(momentum, momentum0, atol=1e-12)
    np.testing.assert_allclose(state.rotation @ state.rotation.T, np.eye(3), atol=1e-12)
    assert abs(mechanical_energy(grav_free, state) - e0) < 0.02 * e0
    assert np.linalg.norm(state.quaternion()) == pytest.approx(1.0)


@pytest.mark.parametrize('name', ['ipanema_8', 'spatial_8prpr'])
def test_allocated_tensions_hold_the_platform(name):
    robot = load_robot(name)
    pose = np.array([0.2, -0.1, 1.05, 0.0, 0.0, 0.0])
    problem = ss.spatial_allocation_problem(robot, pose, None, -ss.gravity_wrench(robot, pose))
    result = TensionAllocator().solve(problem)
    assert result.ok
    x = np.asarray(result.x)
    tensions, forces = x[:8], x[8:]
    state = initial_state(robot, pose, tensions=tensions)
    params = SpatialSimParameters(dt=1e-3, winch_time_constant=0.0)
    for _ in range(500):
        state = step(robot, state, tensions, forces, params=params)
    np.testing.assert_allclose(state.pose(robot)[:3], pose[:3], atol=1e-6)
    np.testing.assert_allclose(state.pose(robot)[3:], 0.0, atol=1e-6)
    np.testing.assert_allclose(state.sliders, robot.home_sliders(), atol=1e-6)
    # The upper sliders hold their cable's downward pull plus their 2 kg carriage.
    if robot.n_sliders:
        c = ss.spatial_wrench_jacobian(robot, pose).geometry.rail_projection
        np.testing.assert_allclose(forces, c * tensions + 2.0 * 9.81, atol=1e-6)
    # Without the slider forces the upper carriages are dragged down their rails by their cables.
    if robot.n_sliders:
        free = initial_state(robot, pose, tensions=tensions)
        for _ in range(200):
            free = step(robot, free, tensions, np.zeros(8), params=params)
        assert np.all(free.sliders[:4] < robot.home_sliders()[:4] - 1e-3)


def test_winch_lag_and_bad_commands():
    robot = load_robot('ipanema_8')
    state = initial_state(robot)
    params = SpatialSimParameters(dt=1e-3, winch_time_constant=0.01)
    state = step(robot, state, np.full(8, 1000.0), params=params)  # clamped to 720 N, first-order lag
    np.testing.assert_allclose(state.tensions, 7.2 + (720 - 7.2) * (1 - np.exp(-0.1)))
    with pytest.raises(InputError, match='tension_command'):
        step(robot, state, np.zeros(3))
    with pytest.raises(InputError, match='dt'):
        SpatialSimParameters(dt=0.0)
