"""Tension distribution on the bundled robots: statics and paper formulations, frames, slider rows."""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from rcdpr_ros.core.allocation import (STATUS_INFEASIBLE, STATUS_OPTIMAL, AllocationProblem, AllocationSettings,
                                       TensionAllocator, allocate, allocation_problem)
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import wrench_jacobian

from problems import feasible_actuation, sample_configuration

ROBOTS = ['paper_4rpr', 'paper_4prpr', 'lab_4prpr', 'paper_3rpr_1prpr']


@pytest.mark.parametrize('frame', ['platform', 'world'])
@pytest.mark.parametrize('formulation', ['statics', 'paper'])
@pytest.mark.parametrize('name', ROBOTS)
def test_feasible_wrenches_on_robots_are_met_exactly(name, formulation, frame):
    robot = load_robot(name)
    # zlib.crc32 of the text: stable across processes (hash() of a str is randomised per process)
    rng = np.random.default_rng(zlib.crc32(f'{name}/{formulation}/{frame}'.encode()))
    solved = closed_form_used = 0
    for _ in range(12):
        pose, sliders = sample_configuration(robot, rng)
        jac = wrench_jacobian(robot, pose, sliders, formulation=formulation, frame=frame)
        x_f = feasible_actuation(robot, jac, rng)
        if x_f is None:
            continue
        wrench = jac.matrix @ x_f
        problem = allocation_problem(robot, pose, sliders, wrench, frame=frame, formulation=formulation)
        assert problem.columns == robot.actuator_names
        res = TensionAllocator().solve(problem)
        assert res.status == STATUS_OPTIMAL
        assert res.residual.wrench <= 1e-9 * max(1.0, np.max(np.abs(wrench)))
        assert res.residual.equality <= 1e-9 * max(1.0, np.max(np.abs(wrench)))
        assert np.all(res.x >= jac.lower) and np.all(res.x <= jac.upper)
        ref = allocate(problem, 'quadprog')
        scale = max(1.0, float(np.max(np.abs(jac.upper))))
        np.testing.assert_allclose(res.x, ref.x, atol=1e-8 * scale)
        osqp = allocate(problem, 'osqp')
        assert osqp.status == STATUS_OPTIMAL and osqp.solver == 'osqp', (osqp.solver, osqp.message)
        np.testing.assert_allclose(osqp.x, res.x, atol=1e-7 * scale)
        heuristic = allocate(problem, 'closed_form')
        if heuristic.solver == 'closed_form':   # otherwise it found no feasible point and fell back to DAQP
            assert heuristic.status == STATUS_OPTIMAL
            assert heuristic.residual.wrench <= 1e-9 * max(1.0, np.max(np.abs(wrench)))
            assert heuristic.residual.equality <= 1e-9 * max(1.0, np.max(np.abs(wrench)))
            assert np.all(heuristic.x >= jac.lower) and np.all(heuristic.x <= jac.upper)
            assert heuristic.objective >= res.objective - 1e-9 * max(1.0, abs(res.objective))
            closed_form_used += 1
        if problem.n_actuators - problem.constraint_matrix().shape[0] == 1:
            exact = allocate(problem, 'nullspace')
            assert exact.solver == 'nullspace'
            np.testing.assert_allclose(exact.x, res.x, atol=1e-8 * scale)
        solved += 1
    assert solved >= 6
    assert closed_form_used >= 1      # the heuristic was compared on at least one pose


def test_paper_4prpr_statics_slider_forces_balance_the_cable_pull():
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(20)
    for _ in range(10):
        pose, sliders = sample_configuration(robot, rng)
        jac = wrench_jacobian(robot, pose, sliders)
        x_f = feasible_actuation(robot, jac, rng)
        if x_f is None:
            continue
        res = allocate(allocation_problem(robot, pose, sliders, jac.matrix @ x_f))
        c = jac.geometry.rail_projection
        assert res.status == STATUS_OPTIMAL
        np.testing.assert_allclose(res.slider_forces, c * res.tensions, atol=1e-12)
        assert np.all(np.abs(res.slider_forces) <= 0.1)
        assert np.all(jac.matrix[:, 4:] == 0.0)      # sliders add no platform wrench in statics


def test_slider_acceleration_changes_the_slider_force_by_its_mass_times_acceleration():
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(21)
    pose, sliders = np.array([0.02, -0.01, 0.05]), robot.slider_home - np.array([0.1, -0.1, -0.1, 0.1])
    jac = wrench_jacobian(robot, pose, sliders)
    accel = np.array([0.4, -0.3, 0.0, 0.2])
    x_f = feasible_actuation(robot, jac, rng, slider_accel=accel)
    assert x_f is not None
    wrench = jac.matrix @ x_f
    # T_ref at the feasible tensions and a tiny slider-force weight: the tensions are fixed by the wrench
    # and T_ref alone, so only the slider forces react to the acceleration
    settings = AllocationSettings(tension_reference=tuple(x_f[:4]), slider_force_weight=1e-9)
    still = allocate(allocation_problem(robot, pose, sliders, wrench), settings=settings)
    moving = allocate(allocation_problem(robot, pose, sliders, wrench, slider_accel=accel), settings=settings)
    assert still.status == moving.status == STATUS_OPTIMAL
    c = jac.geometry.rail_projection
    np.testing.assert_allclose(moving.slider_forces - c * moving.tensions, robot.slider_mass * accel, atol=1e-12)
    np.testing.assert_allclose(moving.tensions, still.tensions, atol=1e-6)
    np.testing.assert_allclose(moving.slider_forces - still.slider_forces, robot.slider_mass * accel, atol=1e-6)
    # the platform wrench is still met while the sliders accelerate
    np.testing.assert_allclose(moving.achieved_wrench, wrench, atol=1e-12)


def test_platform_and_world_frame_requests_give_the_same_forces():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(22)
    pose = np.array([0.1, -0.05, 0.3])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    for formulation in ('statics', 'paper'):
        jac = wrench_jacobian(robot, pose, None, formulation=formulation, frame='platform')
        wrench_platform = jac.matrix @ feasible_actuation(robot, jac, rng)
        wrench_world = np.array([c * wrench_platform[0] - s * wrench_platform[1],
                                 s * wrench_platform[0] + c * wrench_platform[1], wrench_platform[2]])
        a = allocate(allocation_problem(robot, pose, None, wrench_platform, 'platform', formulation))
        b = allocate(allocation_problem(robot, pose, None, wrench_world, 'world', formulation))
        assert a.status == b.status == STATUS_OPTIMAL
        np.testing.assert_allclose(a.x, b.x, atol=1e-9)
        np.testing.assert_allclose(b.achieved_wrench, wrench_world, atol=1e-9)
        np.testing.assert_allclose(a.achieved_wrench, wrench_platform, atol=1e-9)


def test_paper_formulation_uses_slider_columns_and_no_equality_rows():
    robot = load_robot('paper_4prpr')
    problem = allocation_problem(robot, [0.0, 0.0, 0.0], None, [0.3, 0.0, 0.0], formulation='paper')
    assert problem.equality_matrix.shape == (0, 8) and np.any(problem.matrix[:, 4:] != 0.0)
    res = allocate(problem)
    assert res.status == STATUS_OPTIMAL
    statics = allocate(allocation_problem(robot, [0.0, 0.0, 0.0], None, [0.3, 0.0, 0.0]))
    # the statics model is capped by the sliders (0.1 N) and cannot push 0.3 N sideways at home
    assert statics.status == STATUS_INFEASIBLE
    assert np.all(np.abs(statics.slider_forces) <= 0.1)
    assert statics.residual.wrench > 1e-3


def test_passive_slider_row_forces_the_rail_component_to_zero():
    robot = load_robot('paper_4prpr').with_slider_status({'slider1': 'passive'})
    pose, sliders = np.array([0.0, 0.0, 0.0]), np.array([0.45, -0.5, -0.5, 0.5])
    problem = allocation_problem(robot, pose, sliders, [0.0, 0.0, 0.0])
    assert 'passive:slider1' in problem.equality_names
    c = wrench_jacobian(robot, pose, sliders).geometry.rail_projection
    assert abs(c[0]) > 0.1                 # the cable is not perpendicular to the rail here
    res = allocate(problem)
    assert res.status == STATUS_OPTIMAL
    assert abs(res.tensions[0]) <= 1e-12   # a passive carriage cannot hold a pull along its rail
    assert res.residual.equality <= 1e-12
    # three cables on three DOF have no internal-force direction: zero wrench means zero tension
    np.testing.assert_allclose(res.tensions, 0.0, atol=1e-12)


def test_robot_helper_validates_slider_accel():
    robot = load_robot('paper_4prpr')
    with pytest.raises(InputError, match='slider_accel'):
        allocation_problem(robot, [0.0, 0.0, 0.0], None, [0.0, 0.0, 0.0], slider_accel=[0.1, 0.2])
    with pytest.raises(InputError, match='slider_accel'):
        allocation_problem(robot, [0.0, 0.0, 0.0], None, [0.0, 0.0, 0.0], slider_accel=[0.1, np.nan, 0, 0])


def test_control_loop_along_a_path_stays_optimal_and_rate_limited():
    robot = load_robot('lab_4prpr')
    allocator = TensionAllocator(settings=AllocationSettings(max_step=5.0, rate_weight=0.1))
    prev = None
    for k in range(80):
        pose = np.array([0.2 * np.sin(0.05 * k), 0.1 * np.sin(0.03 * k), 0.1 * np.sin(0.04 * k)])
        problem = allocation_problem(robot, pose, None, [3.0 * np.cos(0.1 * k), 2.0, 0.1])
        res = allocator.solve(problem)
        assert isinstance(problem, AllocationProblem)
        assert np.all(res.x >= problem.lower) and np.all(res.x <= problem.upper)
        if prev is not None:
            assert np.max(np.abs(res.x - prev)) <= 5.0 + 1e-12
        if k > 10:      # after the start-up transient the limit no longer binds
            assert res.status == STATUS_OPTIMAL
        prev = res.x
