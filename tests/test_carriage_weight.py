"""Carriage weight along inclined rails in the statics model (``wrench.carriage_gravity``).

An active slider's carriage on an inclined rail feels its weight along the rail, so its equilibrium is
``F_j - c_i T_i = m_j (a_j - g . d_j)``. The oracle here is the simulator's own force model
(``core.sim``: cable pull plus gravity on each carriage), which the statics code does not use.
"""
import dataclasses

import numpy as np
import pytest

from problems import inclined_rail_robot
from rcdpr_ros.core import allocation_loop as AL
from rcdpr_ros.core import aws, reconfiguration, sim, wrench
from rcdpr_ros.core.allocation import AllocationProblem, AllocationSettings, TensionAllocator
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot

ROBOT = inclined_rail_robot()


def carriage_net_force(robot, forces, tensions, pose, sliders):
    """Net force on each active carriage along its rail (N) by the simulator's force model."""
    model = sim._Model.of(robot, sim.SimParameters())
    loads = sim._slider_loads(model, np.asarray(tensions), cable_geometry(robot, np.asarray(pose), np.asarray(sliders)))
    act = list(robot.active_sliders)
    return np.asarray(forces) + loads[act]


def configurations(robot, count, seed):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-0.3, 0.3, count), rng.uniform(-0.2, 0.2, count),
                             rng.uniform(-0.15, 0.15, count)])
    sliders = rng.uniform(robot.slider_travel_min + 0.4, robot.slider_travel_max - 0.4, (count, robot.n_sliders))
    return poses, sliders


def test_gravity_along_the_rails_is_zero_for_the_bundled_robots_and_g_dot_d_otherwise():
    for name in ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr'):
        np.testing.assert_array_equal(wrench.carriage_gravity(load_robot(name)), 0.0)
    np.testing.assert_allclose(wrench.carriage_gravity(ROBOT), -9.81)
    tilted = inclined_rail_robot((-9.81 * 0.6, -9.81 * 0.8))      # rails along x: only the x part counts
    np.testing.assert_allclose(wrench.carriage_gravity(tilted), -9.81 * 0.6)


def test_allocated_slider_forces_hold_every_carriage_against_its_weight():
    allocator = TensionAllocator(settings=AllocationSettings(tension_reference=15.0))
    poses, sliders = configurations(ROBOT, 30, seed=4)
    weight = ROBOT.slider_mass * 9.81
    solved = 0
    for pose, s in zip(poses, sliders):
        jac = wrench.wrench_jacobian(ROBOT, pose, s, frame='world')
        # the platform's own weight, as the pose controller would ask for
        w = np.array([ROBOT.platform.mass * 9.81, 0.0, 0.0])
        sol = allocator.solve(AllocationProblem.from_jacobian(jac, w))
        if sol.status != 'optimal':     # the weight out of reach at this configuration
            continue
        solved += 1
        t, f = sol.x[:ROBOT.n_cables], sol.x[ROBOT.n_cables:]
        np.testing.assert_allclose(carriage_net_force(ROBOT, f, t, pose, s), 0.0, atol=1e-7)
        np.testing.assert_allclose(jac.matrix @ sol.x, w, atol=1e-7)
        # the rows without the weight (the model before) leave each carriage m g = 14.7 N short
        old = dataclasses.replace(jac, carriage_gravity=None)
        sol_old = allocator.solve(AllocationProblem.from_jacobian(old, w))
        assert sol_old.status == 'optimal'
        net = carriage_net_force(ROBOT, sol_old.x[ROBOT.n_cables:], sol_old.x[:ROBOT.n_cables], pose, s)
        np.testing.assert_allclose(np.abs(net), weight, rtol=1e-6)
    assert solved >= 10, solved


def test_the_kernel_path_and_the_reference_give_the_same_rows_with_the_weight():
    kernel = wrench.WrenchKernel(ROBOT, 'world')
    rng = np.random.default_rng(8)
    for pose, s in zip(*configurations(ROBOT, 6, seed=9)):
        kernel.update(pose, s)
        ref = wrench.wrench_jacobian(ROBOT, pose, s, frame='world')
        a = rng.normal(0.0, 2.0, ROBOT.n_sliders)
        np.testing.assert_array_equal(kernel.equality_rhs(a), ref.equality_rhs(a))
        np.testing.assert_allclose(ref.equality_rhs(a), ROBOT.slider_mass * (a + 9.81), rtol=1e-15)
        np.testing.assert_allclose(ref.equality_rhs(), ROBOT.slider_mass * 9.81, rtol=1e-15)


def test_wrench_sets_and_the_planner_bounds_include_the_weight():
    poses, sliders = configurations(ROBOT, 8, seed=2)
    g = cable_geometry(ROBOT, poses, sliders)
    _, lo, hi, _ = aws.aws_generators(ROBOT, poses, sliders, frame='world')
    lo_ref, hi_ref = wrench.effective_tension_bounds(ROBOT, g, np.full((8, ROBOT.n_sliders), 9.81))
    np.testing.assert_array_equal(lo, lo_ref)
    np.testing.assert_array_equal(hi, hi_ref)
    # the planner's fused pass gives the same numbers
    _, lo_p, hi_p, _ = reconfiguration.statics_generators(ROBOT, poses, sliders)
    np.testing.assert_allclose(lo_p, lo, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hi_p, hi, rtol=1e-12, atol=1e-12)
    # and the weight moves them: without it the bounds differ where a slider limit binds
    lo0, hi0 = wrench.effective_tension_bounds(ROBOT, g)
    assert np.any(lo0 != lo) or np.any(hi0 != hi)


def test_the_hold_command_balances_each_carriage_and_its_weight():
    pose, s = np.array([0.1, -0.05, 0.05]), ROBOT.home_sliders() * 0.5
    g = cable_geometry(ROBOT, pose, s)
    x = AL.hold_command(ROBOT, g)
    n = ROBOT.n_cables
    np.testing.assert_allclose(carriage_net_force(ROBOT, x[n:], x[:n], pose, s), 0.0, atol=1e-12)


@pytest.mark.parametrize('with_weight', (True, False))
def test_closed_loop_on_inclined_rails_holds_the_carriages_only_with_the_weight_in_the_rows(with_weight, monkeypatch):
    from test_control import InProcessLoop
    if not with_weight:      # the model before: slider rows without the carriage weight
        monkeypatch.setattr(wrench, 'carriage_gravity', lambda robot: np.zeros(robot.n_sliders))
    loop = InProcessLoop(ROBOT)
    loop.ctl.set_goal([0.1, 0.05, 0.0], np.zeros(3), ROBOT.home_sliders(), 0.0)
    loop.run(3.0)
    pos, ang = loop.error()
    sag = np.max(np.abs(loop.sim.state.sliders - ROBOT.home_sliders()))
    if with_weight:
        assert pos < 1e-3 and ang < 2e-3, (pos, ang)
        assert sag < 1e-3, sag
    else:
        assert sag > 1e-2, sag      # each carriage sinks until the hold law's position error carries it


def test_the_fast_planner_and_its_kernel_include_the_weight_like_the_reference():
    from problems import random_planar_poses
    from rcdpr_ros.core.reconfiguration import configuration_margin, plan_sliders_batch
    from rcdpr_ros.core.slider_search import StaticsMarginKernel
    poses = random_planar_poses(ROBOT, 400, seed=6, phi=0.3)
    rng = np.random.default_rng(7)
    sliders = rng.uniform(ROBOT.slider_travel_min, ROBOT.slider_travel_max, (400, ROBOT.n_sliders))
    ref = configuration_margin(ROBOT, poses, sliders, 'statics')
    got = StaticsMarginKernel(ROBOT)(poses, sliders)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref)) and np.isfinite(ref).sum() > 100
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * float(np.max(ROBOT.tension_max)))
    level = inclined_rail_robot((0.0, 0.0))     # the weight changes the margins where a slider limit binds
    assert np.any(np.abs(configuration_margin(level, poses, sliders, 'statics') - ref) > 1e-6)
    fast = plan_sliders_batch(ROBOT, poses[:4], budget=600, method='fast')
    slow = plan_sliders_batch(ROBOT, poses[:4], budget=600, method='reference')
    np.testing.assert_allclose(fast.margin, slow.margin, rtol=0, atol=1e-12 * float(np.max(ROBOT.tension_max)))
    np.testing.assert_allclose(fast.sliders, slow.sliders, rtol=0, atol=1e-12)
