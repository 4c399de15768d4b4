"""Reconfiguration planner: rails, ordering, cable lengths, determinism, objectives (seeded, coarse budgets)."""
import dataclasses
import json

import numpy as np
import pytest

from rcdpr_ros.cli import main
from rcdpr_ros.core.aws import robot_capacity_margin, robot_wrench_closure
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.kinematics import cable_lengths
from rcdpr_ros.core.reconfiguration import (FAST_BUDGET, FEASIBILITY_RTOL, configuration_margin,
                                            feasibility_threshold, plan_sliders, plan_sliders_batch, rail_lines,
                                            robot_feasibility_threshold, slider_constraints)
from rcdpr_ros.core.robot import load_robot

from problems import random_planar_poses

BUDGET = 600  # coarse budget: keeps the tests fast


def with_length_limits(robot, lo, hi):
    chains = tuple(dataclasses.replace(c, length_limits=(lo, hi)) for c in robot.chains)
    return dataclasses.replace(robot, chains=chains)


def test_rail_lines_of_bundled_robots_pair_top_and_bottom_sliders():
    for name in ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr'):
        assert rail_lines(load_robot(name)) == [[0, 1], [2, 3]]


@pytest.mark.parametrize('name', ['lab_4prpr', 'paper_4prpr'])
def test_plans_respect_rails_ordering_and_cable_lengths(name):
    robot = load_robot(name)
    gap = 0.05
    poses = random_planar_poses(robot, 6, seed=3)
    batch = plan_sliders_batch(robot, poses, None, budget=BUDGET, min_gap=gap)
    s = batch.sliders
    assert np.all(s >= robot.slider_travel_min - 1e-12) and np.all(s <= robot.slider_travel_max + 1e-12)
    # Home order: slider1 right of slider2 (top rail), slider4 right of slider3 (bottom rail).
    assert np.all(s[:, 0] - s[:, 1] >= gap - 1e-12)
    assert np.all(s[:, 3] - s[:, 2] >= gap - 1e-12)
    lengths = cable_lengths(robot, poses, s)
    assert np.all(lengths >= robot.length_min) and np.all(lengths <= robot.length_max)
    # The reported margin is the core's margin at the chosen sliders, and it never drops below the start.
    np.testing.assert_allclose(batch.margin, robot_capacity_margin(robot, poses, s), rtol=0, atol=1e-12)
    assert np.all(batch.gain >= -1e-12)
    np.testing.assert_allclose(batch.gain, batch.margin - batch.margin_before, atol=1e-12)
    np.testing.assert_allclose(batch.travel, np.abs(s - robot.home_sliders()).sum(axis=1), atol=1e-12)
    assert np.all(batch.evaluations <= BUDGET)


def test_planner_strictly_improves_the_paper_robot_at_the_centre():
    robot = load_robot('paper_4rpr')
    plan = plan_sliders(robot, [0.0, 0.0, 0.0], budget=BUDGET)
    assert plan.margin_before == pytest.approx(robot_capacity_margin(robot, [0.0, 0.0, 0.0]), abs=1e-12)
    assert plan.gain > 0.1  # 0.218 at the corners; sliders moved inwards give > 0.3
    assert plan.reached and plan.objective == 'max_margin'


def test_planner_is_deterministic_and_batch_equals_single():
    robot = load_robot('lab_4prpr')
    poses = random_planar_poses(robot, 3, seed=5)
    batch = plan_sliders_batch(robot, poses, None, budget=BUDGET, seed=7)
    again = plan_sliders_batch(robot, poses, None, budget=BUDGET, seed=7)
    np.testing.assert_array_equal(batch.sliders, again.sliders)
    np.testing.assert_array_equal(batch.margin, again.margin)
    for p in range(len(poses)):
        single = plan_sliders(robot, poses[p], None, budget=BUDGET, seed=7)
        np.testing.assert_allclose(single.sliders, batch.sliders[p], atol=1e-12)
        assert single.margin == pytest.approx(batch.margin[p], abs=1e-10)
        assert single.evaluations == batch.evaluations[p]


def test_min_travel_reaches_target_with_less_travel_than_max_margin():
    robot = load_robot('paper_4prpr')
    pose = [0.05, -0.05, 0.1]
    best = plan_sliders(robot, pose, budget=BUDGET)
    target = best.margin_before + 0.3 * (best.margin - best.margin_before)
    plan = plan_sliders(robot, pose, objective='min_travel', target_margin=target, budget=BUDGET)
    assert plan.reached and plan.margin >= target
    assert plan.travel < best.travel
    assert plan.travel == pytest.approx(np.abs(plan.sliders - robot.home_sliders()).sum(), abs=1e-12)
    assert plan.margin == pytest.approx(float(robot_capacity_margin(robot, pose, plan.sliders)), abs=1e-12)
    # Already satisfied: no motion, a single evaluation.
    easy = plan_sliders(robot, pose, objective='min_travel', target_margin=best.margin_before - 1.0, budget=BUDGET)
    assert easy.travel == 0.0 and easy.evaluations == 1
    np.testing.assert_array_equal(easy.sliders, robot.home_sliders())
    # Unreachable: not reached, the best margin found is returned.
    hard = plan_sliders(robot, pose, objective='min_travel', target_margin=10.0, budget=BUDGET)
    assert not hard.reached and hard.margin < 10.0 and hard.margin > best.margin_before


def test_only_movable_sliders_move_and_passive_sliders_stay():
    robot = load_robot('lab_4prpr')
    cur = np.array([0.5, -0.5, -0.5, 0.5])
    plan = plan_sliders(robot, [0.1, 0.0, 0.0], cur, movable=['slider1', 'slider4'], budget=BUDGET)
    assert plan.movable == ('slider1', 'slider4')
    np.testing.assert_array_equal(plan.sliders[[1, 2]], cur[[1, 2]])
    passive = robot.with_slider_status({'slider2': 'passive'})
    plan = plan_sliders(passive, [0.1, 0.0, 0.0], cur, budget=BUDGET)
    assert 'slider2' not in plan.movable and plan.sliders[1] == cur[1]


def test_no_admissible_configuration_keeps_current_sliders():
    robot = with_length_limits(load_robot('lab_4prpr'), 0.05, 0.3)  # far too short everywhere
    plan = plan_sliders(robot, [0.0, 0.0, 0.0], budget=BUDGET)
    assert plan.margin == -np.inf and plan.margin_before == -np.inf and not plan.reached
    assert plan.gain == 0.0
    np.testing.assert_array_equal(plan.sliders, robot.home_sliders())
    d = plan.as_dict()
    assert d['margin'] is None and d['gain'] == 0.0


def test_configuration_margin_masks_cable_length_violations():
    robot = with_length_limits(load_robot('lab_4prpr'), 0.05, 1.6)
    poses = np.array([[0.0, 0.0, 0.0], [0.6, 0.6, 0.0]])
    s = np.tile(robot.home_sliders(), (2, 1))
    lengths = cable_lengths(robot, poses, s)
    ok = np.all(lengths <= 1.6, axis=1)
    assert ok.tolist() == [True, False]
    m = configuration_margin(robot, poses, s)
    assert m[1] == -np.inf and m[0] == pytest.approx(float(robot_capacity_margin(robot, poses[0], s[0])))


def test_constraints_detect_crossing_and_fast_budget_is_cheaper():
    robot = load_robot('lab_4prpr')
    cons = slider_constraints(robot, min_gap=0.1)
    signs = cons.order_signs(robot.home_sliders(), robot.home_sliders())
    assert signs.tolist() == [1.0, -1.0]  # slider1 ahead of slider2; slider3 behind slider4
    ok = cons.admissible(np.array([[0.5, 0.45, -0.5, 0.5], [0.5, 0.3, -0.5, 0.5], [0.96, 0.0, 0.0, 0.5]]), signs)
    assert ok.tolist() == [False, True, False]  # gap too small; fine; beyond the rail end
    fast = plan_sliders(robot, [0.2, 0.1, 0.05], budget=FAST_BUDGET)
    assert fast.evaluations <= FAST_BUDGET and fast.gain > 0


def test_invalid_planner_input_names_the_field():
    robot = load_robot('lab_4prpr')
    with pytest.raises(InputError, match='objective'):
        plan_sliders(robot, [0, 0, 0], objective='fastest')
    with pytest.raises(InputError, match='budget'):
        plan_sliders(robot, [0, 0, 0], budget=3)
    with pytest.raises(InputError, match='movable'):
        plan_sliders(robot, [0, 0, 0], movable=['slider9'])
    with pytest.raises(InputError, match='min_gap'):
        plan_sliders(robot, [0, 0, 0], min_gap=-1.0)
    with pytest.raises(InputError, match='pose'):
        plan_sliders(robot, [0, 0, np.nan])


def test_plan_cli_json_matches_the_core(capsys):
    code = main(['plan', 'lab_4prpr', '--pose', '0.3', '0.2', '0.1', '--budget', str(BUDGET), '--min-gap', '0.05',
                 '--json'])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    robot = load_robot('lab_4prpr')
    s = np.array([out['sliders'][n] for n in robot.slider_names])
    assert out['margin'] == pytest.approx(float(robot_capacity_margin(robot, [0.3, 0.2, 0.1], s)), abs=1e-12)
    assert s[0] - s[1] >= 0.05 - 1e-12 and s[3] - s[2] >= 0.05 - 1e-12
    single = plan_sliders(robot, [0.3, 0.2, 0.1], budget=BUDGET, min_gap=0.05)
    np.testing.assert_allclose(s, single.sliders, atol=1e-12)
    # An unreachable target: exit code 1; bad input: 2.
    assert main(['plan', 'lab_4prpr', '--pose', '0', '0', '0', '--objective', 'min_travel', '--target-margin', '1e6',
                 '--budget', str(BUDGET)]) == 1
    assert main(['plan', 'lab_4prpr', '--pose', '0', '0', '0', '--current', '0.1']) == 2


def test_default_goal_is_wrench_closure_when_the_required_set_is_the_zero_wrench():
    # paper_4rpr at phi = 0.5: no closure with the sliders at home, yet the zero wrench is available
    # (T_min = 0), so its margin is 0 up to round-off and ">= 0" used to count as reached with no travel.
    robot = load_robot('paper_4rpr')
    pose = [0.0, 0.0, 0.5]
    assert not robot_wrench_closure(robot, pose)
    assert abs(float(robot_capacity_margin(robot, pose))) < 1e-12
    tol = FEASIBILITY_RTOL * float(robot.tension_max.max())
    assert feasibility_threshold(None, 1.0) == FEASIBILITY_RTOL
    assert robot_feasibility_threshold(robot, [[-0.1, -0.1, -0.01], [0.1, 0.1, 0.01]]) == -tol
    stuck = plan_sliders(robot, pose, objective='min_travel', movable=[], budget=BUDGET)
    assert not stuck.reached and stuck.travel == 0.0 and stuck.target_margin == pytest.approx(tol)
    plan = plan_sliders(robot, pose, objective='min_travel', budget=BUDGET)
    assert plan.reached and plan.travel > 0.05 and plan.margin >= tol
    assert robot_wrench_closure(robot, pose, plan.sliders)
    best = plan_sliders(robot, pose, budget=BUDGET)
    assert best.reached and best.margin > plan.margin
    # With home sliders only (max_margin, nothing movable) the goal is not reached either.
    assert not plan_sliders(robot, pose, movable=[], budget=BUDGET).reached
    # A required box keeps "margin >= -tol": the box around 0 is not available without closure.
    box = [[-0.01, -0.01, -0.001], [0.01, 0.01, 0.001]]
    assert not plan_sliders(robot, pose, required=box, movable=[], budget=BUDGET).reached


def test_plan_cli_default_goal_on_a_pose_without_closure(capsys):
    args = ['plan', 'paper_4rpr', '--pose', '0', '0', '0.5', '--objective', 'min_travel', '--budget', str(BUDGET),
            '--json']
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['goal'] == 'wrench closure' and out['reached'] and out['travel'] > 0.05 and out['margin'] > 0
    assert main(args + ['--movable', 'slider2']) == 1      # slider 2 alone cannot restore closure here
    out = json.loads(capsys.readouterr().out)
    assert not out['reached'] and out['margin'] < FEASIBILITY_RTOL


def test_plan_cli_takes_several_poses_and_a_csv_file(tmp_path, capsys):
    robot = load_robot('lab_4prpr')
    poses = np.array([[0.3, 0.2, 0.1], [-0.2, 0.1, 0.0], [0.0, -0.3, -0.15]])
    path = tmp_path / 'poses.csv'
    path.write_text('x,y,phi\n# a comment\n' + '\n'.join(','.join(f'{v:g}' for v in p) for p in poses[1:]) + '\n')
    code = main(['plan', 'lab_4prpr', '--pose', *map(str, poses[0]), '--poses', str(path), '--budget', str(BUDGET),
                 '--json'])
    out = json.loads(capsys.readouterr().out)
    batch = plan_sliders_batch(robot, poses, None, budget=BUDGET)
    assert code == (0 if batch.reached.all() else 1)
    assert out['poses'] == 3 and len(out['plans']) == 3 and out['reached'] == int(batch.reached.sum())
    for p, entry in enumerate(out['plans']):
        np.testing.assert_allclose(entry['pose'], poses[p])
        s = np.array([entry['sliders'][n] for n in robot.slider_names])
        np.testing.assert_allclose(s, batch.sliders[p], atol=1e-12)
        assert entry['margin'] == pytest.approx(float(robot_capacity_margin(robot, poses[p], s)), abs=1e-12)
        assert entry['reached'] == bool(batch.reached[p])
    # --pose repeated gives the same plans; text output has one block per pose.
    assert main(['plan', 'lab_4prpr', '--pose', '0.3', '0.2', '0.1', '--pose', '-0.2', '0.1', '0', '--budget',
                 str(BUDGET)]) == (0 if batch.reached[:2].all() else 1)
    text = capsys.readouterr().out
    assert text.count('\npose [') == 2 and 'poses reached' in text
    # Malformed files and no pose at all are input errors (exit 2).
    bad = tmp_path / 'bad.csv'
    bad.write_text('0.1,0.2,0.0\n0.1,0.2\n')
    assert main(['plan', 'lab_4prpr', '--poses', str(bad)]) == 2
    assert 'line 2' in capsys.readouterr().err
    assert main(['plan', 'lab_4prpr', '--poses', str(tmp_path / 'missing.csv')]) == 2
    assert main(['plan', 'lab_4prpr']) == 2


def test_pose_controller_rejection_says_the_planner_found_no_placement():
    # The planner is a bounded search: the controller's rejection must not claim that no placement exists.
    from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings, PoseGains
    robot = load_robot('lab_4prpr')
    loop = PoseControlLoop(robot, PoseControlSettings(gains=PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45])))
    d = loop.set_goal([0.0, 0.0, 1.5], np.zeros(3), robot.home_sliders(), 0.0)
    assert not d.accepted and d.margin_planned < 0
    assert 'not wrench-feasible for any placement of slider1, slider2, slider3, slider4 the planner found' in d.reason
