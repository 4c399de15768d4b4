"""Fast slider search against the reference planner: the fused margin kernel and the fast max-margin plans.

Every bundled planar robot, seeded random poses: the fast method must give the reference's plans (margins
equal or better by at most round-off, the same sliders), sliders inside their rails and rail order, and a
reported margin equal to a fresh ``configuration_margin`` of the planned sliders.
"""
import dataclasses

import numpy as np
import pytest

from rcdpr_ros.core.aws import robot_capacity_margin
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.reconfiguration import (DEFAULT_BUDGET, FAST_BUDGET, configuration_margin, plan_sliders,
                                            plan_sliders_batch, slider_constraints)
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.slider_search import StaticsMarginKernel, fast_max_margin
from rcdpr_ros.core.workspace import sweep_workspace, workspace_grid

from problems import random_planar_poses

PLANAR = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr')
#: Margins of the fast method may differ from the reference's by round-off only (relative to the margin scale).
RTOL = 1e-12
BOX = [[-0.02, -0.01, -0.002], [0.01, 0.02, 0.001]]


def scale(robot):
    return float(np.max(robot.tension_max))


def random_sliders(robot, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.slider_travel_min, robot.slider_travel_max, (n, robot.n_sliders))


def with_length_limits(robot, lo, hi):
    chains = tuple(dataclasses.replace(c, length_limits=(lo, hi)) for c in robot.chains)
    return dataclasses.replace(robot, chains=chains)


@pytest.mark.parametrize('name', PLANAR)
@pytest.mark.parametrize('required', [None, BOX])
def test_kernel_equals_the_reference_margin(name, required):
    robot = load_robot(name)
    poses = random_planar_poses(robot, 3000, seed=2, phi=0.6)
    sliders = random_sliders(robot, 3000, seed=3)
    kernel = StaticsMarginKernel(robot, required)
    ref = configuration_margin(robot, poses, sliders, 'statics', required)
    got = kernel(poses, sliders)                          # one pose per row (several blocks)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    np.testing.assert_allclose(got, ref, rtol=0, atol=RTOL * scale(robot))
    one = kernel(poses[7], sliders[:500])                 # one pose shared by every row
    np.testing.assert_allclose(one, configuration_margin(robot, poses[7], sliders[:500], 'statics', required),
                               rtol=0, atol=RTOL * scale(robot))
    assert kernel(poses[0], sliders[:0]).shape == (0,)


def test_kernel_marks_cable_length_violations_and_passive_sliders_like_the_reference():
    robot = with_length_limits(load_robot('lab_4prpr'), 0.05, 1.6)
    poses = random_planar_poses(robot, 2000, seed=4, phi=0.6)
    sliders = random_sliders(robot, 2000, seed=5)
    ref = configuration_margin(robot, poses, sliders)
    got = StaticsMarginKernel(robot)(poses, sliders)
    assert 0 < np.isneginf(ref).sum() < ref.size          # both kinds of configurations occur
    assert np.array_equal(np.isneginf(got), np.isneginf(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=0, atol=RTOL * scale(robot))
    passive = load_robot('paper_4prpr').with_slider_status({'slider2': 'passive', 'slider3': 'locked'})
    ref = configuration_margin(passive, poses * 0.4, sliders * 0.5)
    np.testing.assert_allclose(StaticsMarginKernel(passive)(poses * 0.4, sliders * 0.5), ref, rtol=0, atol=1e-12)


def test_kernel_hands_flat_sets_to_the_reference():
    # paper_4rpr at phi = 0.5 with home sliders: no wrench closure, a flat-or-degenerate AWS whose margin is 0
    robot = load_robot('paper_4rpr')
    pose = np.array([0.0, 0.0, 0.5])
    s = np.tile(robot.home_sliders(), (20, 1))
    ref = configuration_margin(robot, pose, s)
    np.testing.assert_allclose(StaticsMarginKernel(robot)(pose, s), ref, rtol=0, atol=1e-15)
    assert abs(float(ref[0])) < 1e-12


def check_plans(robot, poses, fast, ref, budget, gap=0.0, required=None):
    tol = RTOL * scale(robot)
    assert np.all(fast.margin >= ref.margin - tol)                     # equal or better
    np.testing.assert_allclose(fast.margin, ref.margin, rtol=0, atol=tol)
    np.testing.assert_allclose(fast.sliders, ref.sliders, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.evaluations, ref.evaluations)
    assert np.all(fast.evaluations <= budget)
    s = fast.sliders
    assert np.all(s >= robot.slider_travel_min - 1e-12) and np.all(s <= robot.slider_travel_max + 1e-12)
    assert np.all(s[:, 0] - s[:, 1] >= gap - 1e-12) and np.all(s[:, 3] - s[:, 2] >= gap - 1e-12)
    fresh = configuration_margin(robot, poses, s, 'statics', required)
    np.testing.assert_allclose(fast.margin, fresh, rtol=0, atol=tol)
    # and the AWS's own capacity margin at the planned sliders (no length check; the plans respect them)
    np.testing.assert_allclose(fast.margin, robot_capacity_margin(robot, poses, s, 'statics', required), rtol=0,
                               atol=tol)
    np.testing.assert_allclose(fast.margin_before, ref.margin_before, rtol=0, atol=tol)
    np.testing.assert_array_equal(fast.reached, ref.reached)


@pytest.mark.parametrize('name', PLANAR)
@pytest.mark.parametrize('budget', [600, FAST_BUDGET, DEFAULT_BUDGET])
def test_fast_plans_equal_the_reference_on_random_poses(name, budget):
    robot = load_robot(name)
    poses = random_planar_poses(robot, 5, seed=17, phi=0.5)
    ref = plan_sliders_batch(robot, poses, budget=budget, method='reference')
    fast = plan_sliders_batch(robot, poses, budget=budget, method='fast')
    check_plans(robot, poses, fast, ref, budget)
    assert np.all(fast.margin > fast.margin_before - 1e-12)
    # one pose at a time (several step halvings per call): the same plans
    for p in (0, 3):
        one = plan_sliders(robot, poses[p], budget=budget)
        assert one.margin == pytest.approx(float(ref.margin[p]), abs=RTOL * scale(robot))
        np.testing.assert_allclose(one.sliders, ref.sliders[p], rtol=0, atol=1e-12)
        assert one.evaluations == ref.evaluations[p]


@pytest.mark.parametrize('name', ['lab_4prpr', 'paper_4prpr'])
def test_fast_plans_equal_the_reference_with_gap_subset_box_and_current_sliders(name):
    robot = load_robot(name)
    poses = random_planar_poses(robot, 4, seed=23, phi=0.4)
    cur = robot.home_sliders() * 0.6
    kw = dict(budget=FAST_BUDGET, min_gap=0.05, required=BOX)
    check_plans(robot, poses, plan_sliders_batch(robot, poses, cur, method='fast', **kw),
                plan_sliders_batch(robot, poses, cur, method='reference', **kw), FAST_BUDGET, gap=0.05, required=BOX)
    sub = dict(budget=FAST_BUDGET, movable=['slider1', 'slider4'], seed=3)
    fast = plan_sliders_batch(robot, poses, cur, method='fast', **sub)
    ref = plan_sliders_batch(robot, poses, cur, method='reference', **sub)
    check_plans(robot, poses, fast, ref, FAST_BUDGET)
    np.testing.assert_array_equal(fast.sliders[:, [1, 2]], np.tile(cur[[1, 2]], (4, 1)))


def test_fast_method_without_movable_sliders_or_admissible_configuration_keeps_the_current_ones():
    robot = load_robot('paper_4rpr')
    pose = [0.0, 0.0, 0.5]
    for method in ('fast', 'reference'):
        stuck = plan_sliders(robot, pose, movable=[], budget=600, method=method)
        assert not stuck.reached and stuck.travel == 0.0
        np.testing.assert_array_equal(stuck.sliders, robot.home_sliders())
    short = with_length_limits(load_robot('lab_4prpr'), 0.05, 0.3)
    plan = plan_sliders(short, [0.0, 0.0, 0.0], budget=600, method='fast')
    assert plan.margin == -np.inf and plan.margin_before == -np.inf and not plan.reached
    np.testing.assert_array_equal(plan.sliders, short.home_sliders())


def test_paper_formulation_runs_the_reference():
    robot = load_robot('paper_4prpr')
    a = plan_sliders(robot, [0.1, -0.05, 0.1], formulation='paper', budget=600, method='fast')
    b = plan_sliders(robot, [0.1, -0.05, 0.1], formulation='paper', budget=600, method='reference')
    assert a.margin == b.margin and np.array_equal(a.sliders, b.sliders) and a.evaluations == b.evaluations


@pytest.mark.parametrize('name', PLANAR)
def test_fast_min_travel_plans_equal_the_reference(name):
    robot = load_robot(name)
    poses = random_planar_poses(robot, 4, seed=41, phi=0.5)
    best = plan_sliders_batch(robot, poses, budget=600)
    for p, pose in enumerate(poses):
        for target in (None, 0.7 * best.margin[p], 2.0 * best.margin[p]):      # closure, reachable, out of reach
            kw = dict(objective='min_travel', target_margin=target, budget=600)
            a = plan_sliders(robot, pose, method='fast', **kw)
            b = plan_sliders(robot, pose, method='reference', **kw)
            np.testing.assert_array_equal(a.sliders, b.sliders)
            assert a.margin == pytest.approx(b.margin, abs=RTOL * scale(robot))
            assert (a.reached, a.travel, a.evaluations) == (b.reached, b.travel, b.evaluations)
            assert a.margin == pytest.approx(float(configuration_margin(robot, pose, a.sliders)),
                                             abs=RTOL * scale(robot))


def test_a_warm_start_never_lowers_the_margin_and_can_raise_it():
    robot = load_robot('paper_4prpr')
    poses = random_planar_poses(robot, 6, seed=29, phi=0.5)
    cold = plan_sliders_batch(robot, poses, budget=600)
    # warm starts at the cold plan of the neighbouring pose (as in a sweep) and at a far corner
    warm = plan_sliders_batch(robot, poses, budget=600, warm_start=np.roll(cold.sliders, 1, axis=0))
    assert np.all(warm.margin >= cold.margin - 1e-15)
    corner = plan_sliders_batch(robot, poses, budget=600, warm_start=robot.home_sliders())
    assert np.all(corner.margin >= cold.margin - 1e-15)
    np.testing.assert_allclose(warm.margin, configuration_margin(robot, poses, warm.sliders), rtol=0, atol=1e-12)
    # started at a better plan (a larger budget) the warm search keeps at least that margin
    better = plan_sliders_batch(robot, poses, budget=DEFAULT_BUDGET)
    boosted = plan_sliders_batch(robot, poses, budget=600, warm_start=better.sliders)
    assert np.all(boosted.margin >= better.margin - 1e-15)
    assert np.any(boosted.margin > cold.margin + 1e-9)
    # a warm start that breaks the rail order is ignored
    crossed = plan_sliders_batch(robot, poses, budget=600, warm_start=[-0.4, 0.4, 0.4, -0.4])
    np.testing.assert_array_equal(crossed.margin, cold.margin)


def test_method_and_warm_start_are_checked():
    robot = load_robot('lab_4prpr')
    with pytest.raises(InputError, match='method'):
        plan_sliders(robot, [0, 0, 0], method='quick')
    with pytest.raises(InputError, match='warm_start'):
        plan_sliders(robot, [0, 0, 0], method='reference', warm_start=robot.home_sliders())
    with pytest.raises(InputError, match='warm_start'):
        plan_sliders(robot, [0, 0, 0], objective='min_travel', warm_start=robot.home_sliders())
    with pytest.raises(InputError, match='warm_start'):
        plan_sliders(robot, [0, 0, 0], formulation='paper', warm_start=robot.home_sliders())
    with pytest.raises(InputError, match='warm_start'):
        plan_sliders_batch(robot, np.zeros((3, 3)), warm_start=np.zeros((2, 4)))
    with pytest.raises(InputError, match='warm_start'):
        plan_sliders(robot, [0, 0, 0], warm_start=[0.0, 0.0, np.nan, 0.0])
    with pytest.raises(InputError, match='method'):
        sweep_workspace(robot, workspace_grid(robot, 2, 2), sliders='optimal', method='quick')


def test_optimal_sweep_map_is_the_same_with_either_method():
    robot = load_robot('paper_4prpr')
    grid = workspace_grid(robot, 5, 4, (-0.2, 0.1))
    fast = sweep_workspace(robot, grid, sliders='optimal', budget=600)
    ref = sweep_workspace(robot, grid, sliders='optimal', budget=600, method='reference')
    np.testing.assert_array_equal(fast.status, ref.status)
    np.testing.assert_allclose(fast.margin, ref.margin, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.sliders, ref.sliders, rtol=0, atol=1e-12)
    assert fast.evaluations == ref.evaluations


def test_fast_max_margin_levels_do_not_change_the_plan():
    robot = load_robot('lab_4prpr')
    poses = random_planar_poses(robot, 3, seed=31)
    cons = slider_constraints(robot)
    cur = np.tile(robot.home_sliders(), (3, 1))
    runs = [fast_max_margin(robot, poses, cur, None, 1200, cons, 1e-3, 0, levels=lv) for lv in (1, 2, 5)]
    for s, m, before, evals in runs[1:]:
        np.testing.assert_array_equal(s, runs[0][0])
        np.testing.assert_array_equal(m, runs[0][1])
        np.testing.assert_array_equal(evals, runs[0][3])


def six_cable_robot():
    """paper_4prpr plus two fixed-anchor cables at the side midpoints (six generators, mixed chains)."""
    import yaml
    from rcdpr_ros.core.robot import resolve_robot_path, robot_from_dict
    raw = yaml.safe_load(resolve_robot_path('paper_4prpr').read_text())
    raw['name'] = 'six_cables'
    for k, (anchor, attach) in enumerate((([0.5, 0.0], [0.195, 0.0]), ([-0.5, 0.0], [-0.195, 0.0])), start=5):
        raw['chains'].append({'name': f'chain{k}', 'joints': [
            {'name': f'pivot{k}', 'type': 'R', 'status': 'passive', 'anchor': anchor},
            {'name': f'cable{k}', 'type': 'P', 'status': 'active', 'tension': [0.0, 1.0], 'length': [0.01, 1.5]},
            {'name': f'contact{k}', 'type': 'R', 'status': 'passive', 'attachment': attach}]})
    return robot_from_dict(raw, source='six_cables')


def test_kernel_and_fast_plans_with_six_cables():
    # more than four generators: the facet supports add three or more terms, in another order than the
    # reference's, so equality is to round-off
    robot = six_cable_robot()
    poses = random_planar_poses(robot, 2000, seed=6, phi=0.5)
    sliders = random_sliders(robot, 2000, seed=7)
    np.testing.assert_allclose(StaticsMarginKernel(robot)(poses, sliders), configuration_margin(robot, poses, sliders),
                               rtol=0, atol=1e-13)
    few = poses[:4]
    ref = plan_sliders_batch(robot, few, budget=600, method='reference')
    fast = plan_sliders_batch(robot, few, budget=600)
    assert np.all(fast.margin >= ref.margin - 1e-12)
    np.testing.assert_allclose(fast.margin, configuration_margin(robot, few, fast.sliders), rtol=0, atol=1e-12)
