"""Wrench-feasible workspace sweeps: symmetry, agreement with a per-pose loop, optimal sliders, workers."""
import csv
import dataclasses
import json

import numpy as np
import pytest

from rcdpr_ros.cli import main
from rcdpr_ros.core.aws import robot_capacity_margin, robot_wrench_closure
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.kinematics import cable_lengths
from rcdpr_ros.core.workspace import (FEASIBILITY_RTOL, STATUS_CABLE_LENGTH, STATUS_EVALUATED, STATUS_OUTSIDE_FRAME,
                                      WorkspaceMap, compare_workspaces, orientation_range, platform_inside_frame,
                                      sweep_workspace, workspace_grid)
from rcdpr_ros.core.robot import load_robot

BOX = [[-0.1, -0.1, -0.01], [0.1, 0.1, 0.01]]  # required wrench box for the paper robots (N, N, N m)


def test_grid_is_cell_centred_and_covers_the_frame():
    robot = load_robot('lab_4prpr')
    g = workspace_grid(robot, 4, 5, [0.0, 0.1])
    np.testing.assert_allclose(g.x, [-0.75, -0.25, 0.25, 0.75])
    np.testing.assert_allclose(g.y, -g.y[::-1])
    assert g.cell_area * 4 * 5 == pytest.approx(4.0)
    assert g.poses().shape == (4, 5, 2, 3)
    np.testing.assert_allclose(orientation_range(-0.2, 0.2, 3), [-0.2, 0.0, 0.2])
    with pytest.raises(InputError, match='grid.nx'):
        workspace_grid(robot, 0, 5)


def test_platform_inside_frame_uses_the_rotated_rectangle():
    robot = load_robot('paper_4rpr')  # frame 1 x 1 m, platform 0.39 x 0.16 m
    inside = platform_inside_frame(robot, [[0.0, 0.0, 0.0], [0.305, 0.0, 0.0], [0.306, 0.0, 0.0],
                                           [0.0, 0.42, 0.0], [0.0, 0.42, 0.5], [0.0, 0.0, np.pi / 2]])
    assert inside.tolist() == [True, True, False, True, False, True]


def test_paper_4rpr_workspace_is_mirror_symmetric_at_phi_zero():
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 14, 12, [0.0])
    wmap = sweep_workspace(robot, g, required=BOX)
    m = np.where(wmap.evaluated, wmap.margin, 0.0)[:, :, 0]
    assert wmap.feasible.any() and (~wmap.feasible & wmap.evaluated).any()  # a non-trivial map
    np.testing.assert_allclose(m, m[::-1, :], atol=1e-12)
    np.testing.assert_allclose(m, m[:, ::-1], atol=1e-12)
    np.testing.assert_array_equal(wmap.feasible[:, :, 0], wmap.feasible[::-1, :, 0])
    np.testing.assert_array_equal(wmap.feasible[:, :, 0], wmap.feasible[:, ::-1, 0])
    np.testing.assert_array_equal(wmap.status[:, :, 0], wmap.status[::-1, ::-1, 0])


def test_feasible_fraction_matches_a_per_pose_loop_of_the_core():
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 9, 7, [-0.2, 0.0, 0.3])
    wmap = sweep_workspace(robot, g, required=BOX)
    home = robot.home_sliders()
    tol = FEASIBILITY_RTOL * float(robot.tension_max.max())
    feasible = evaluated = 0
    for pose in g.poses().reshape(-1, 3):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        w, h = robot.platform.width / 2, robot.platform.height / 2
        corners = pose[:2] + np.array([[c * a - s * b, s * a + c * b] for a in (-w, w) for b in (-h, h)])
        if np.any(np.abs(corners) > 0.5 + 1e-12):
            continue
        lengths = cable_lengths(robot, pose, home)
        if np.any(lengths < robot.length_min) or np.any(lengths > robot.length_max):
            continue
        evaluated += 1
        feasible += float(robot_capacity_margin(robot, pose, home, 'statics', BOX)) >= -tol
    summary = wmap.summary()
    assert summary['status_counts']['evaluated'] == evaluated
    assert summary['feasible_poses'] == feasible
    assert summary['feasible_fraction'] == pytest.approx(feasible / g.poses().reshape(-1, 3).shape[0])
    assert 0 < feasible < evaluated
    # Per-pose margins too, and the slice areas.
    idx = np.argwhere(wmap.evaluated)
    i, j, k = idx[len(idx) // 2]
    pose = g.poses()[i, j, k]
    assert wmap.margin[i, j, k] == pytest.approx(float(robot_capacity_margin(robot, pose, home, 'statics', BOX)),
                                                 abs=1e-12)
    np.testing.assert_allclose(wmap.feasible_area(), wmap.feasible.sum(axis=(0, 1)) * g.cell_area)


@pytest.mark.parametrize('name, formulation', [('paper_4rpr', 'statics'), ('paper_3rpr_1prpr', 'paper'),
                                               ('lab_4prpr', 'statics')])
def test_default_zero_wrench_means_wrench_closure_not_every_pose(name, formulation):
    # With T_min = 0 the zero wrench is always available (margin >= 0 everywhere): the default
    # criterion must be wrench closure, checked here against the core's closure test (unit bounds).
    robot = load_robot(name)
    g = workspace_grid(robot, 11, 9, [0.0, 0.3, 0.5])
    wmap = sweep_workspace(robot, g, formulation)
    assert wmap.threshold == pytest.approx(FEASIBILITY_RTOL * float(robot.tension_max.max())) and wmap.threshold > 0
    poses = g.poses().reshape(-1, 3)
    home = np.broadcast_to(robot.home_sliders(), (poses.shape[0], robot.n_sliders))
    closure = robot_wrench_closure(robot, poses, home, formulation).reshape(g.shape)
    np.testing.assert_array_equal(wmap.feasible, closure & wmap.evaluated)
    assert wmap.feasible.any()
    if formulation == 'statics':                                  # (the paper model's slider keeps closure)
        assert (wmap.evaluated & ~wmap.feasible).any()
    if name == 'paper_4rpr':
        assert np.all(wmap.margin[wmap.evaluated] >= -1e-12)      # why margin >= -tol was no criterion
        assert wmap.feasible[:, :, 2].sum() == 0                  # closure ends at |phi| = 0.396 (centre)
        assert wmap.summary()['criterion'] == 'wrench_closure'
    # A user box keeps the ">= -tol" criterion, also for a box at the zero wrench with a width.
    boxed = sweep_workspace(robot, g, formulation, [[0, 0, 0], [1e-6, 0, 0]])
    assert boxed.threshold < 0 and boxed.summary()['criterion'] == 'required_set_available'
    np.testing.assert_array_equal(boxed.feasible, boxed.evaluated & (boxed.margin >= boxed.threshold))


def test_workspace_cli_default_reports_no_feasible_pose_without_closure(tmp_path, capsys):
    code = main(['workspace', 'paper_4rpr', '--grid', '9', '9', '--orientations', '0', '0.5', '--quiet',
                 '--no-plots', '--out', str(tmp_path), '--json'])
    assert code == 0
    s = json.loads(capsys.readouterr().out)['maps']['fixed']
    assert s['criterion'] == 'wrench_closure'
    assert s['slices'][1]['feasible_area_m2'] == 0.0 and s['slices'][0]['feasible_area_m2'] > 0
    assert s['feasible_fraction_of_evaluated'] < 1.0


def test_optimal_sliders_never_lower_the_margin_and_enlarge_the_workspace():
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 7, 7, [-0.3, 0.0, 0.3])
    fixed = sweep_workspace(robot, g, required=BOX)
    optimal = sweep_workspace(robot, g, required=BOX, sliders='optimal', budget=300)
    both = fixed.evaluated & optimal.evaluated
    assert np.all(optimal.margin[both] >= fixed.margin[both] - 1e-12)
    assert np.any(optimal.margin[both] > fixed.margin[both] + 0.05)
    cmp = compare_workspaces(fixed, optimal)
    assert cmp['min_pose_gain'] >= -1e-12 and cmp['improved_poses'] > 0
    assert cmp['union_area_m2']['optimal'] > cmp['union_area_m2']['fixed']
    assert cmp['feasible_poses']['gain'] == int(optimal.feasible.sum() - fixed.feasible.sum()) > 0
    # Optimal sliders stay on their rails and in order; the recorded margin is the core's.
    s = optimal.sliders[optimal.evaluated]
    assert np.all(s >= robot.slider_travel_min) and np.all(s <= robot.slider_travel_max)
    assert np.all(s[:, 0] >= s[:, 1]) and np.all(s[:, 3] >= s[:, 2])
    poses = g.poses()[optimal.evaluated]
    np.testing.assert_allclose(optimal.margin[optimal.evaluated],
                               robot_capacity_margin(robot, poses, s, 'statics', BOX), atol=1e-12)


def test_two_workers_give_the_same_maps_as_one():
    robot = load_robot('paper_4prpr')
    g = workspace_grid(robot, 6, 5, [0.0, 0.25])
    for mode, opts in (('fixed', {}), ('optimal', {'budget': 200})):
        one = sweep_workspace(robot, g, required=BOX, sliders=mode, chunk=16, workers=1, **opts)
        two = sweep_workspace(robot, g, required=BOX, sliders=mode, chunk=16, workers=2, **opts)
        np.testing.assert_array_equal(one.margin, two.margin)
        np.testing.assert_array_equal(one.status, two.status)
        np.testing.assert_array_equal(one.sliders, two.sliders)
        assert one.evaluations == two.evaluations


def test_cable_length_exclusions_are_counted_and_progress_is_reported(tmp_path):
    base = load_robot('lab_4prpr')
    robot = dataclasses.replace(base, chains=tuple(dataclasses.replace(c, length_limits=(0.05, 1.8))
                                                   for c in base.chains))
    g = workspace_grid(robot, 8, 8, [0.0])
    calls = []
    wmap = sweep_workspace(robot, g, chunk=10, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (64, 64) and len(calls) == 7
    poses = g.poses().reshape(-1, 3)
    status = wmap.status.reshape(-1)
    inside = platform_inside_frame(robot, poses)
    too_long = np.any(cable_lengths(robot, poses, robot.home_sliders()) > 1.8, axis=1)
    np.testing.assert_array_equal(status == STATUS_OUTSIDE_FRAME, ~inside)
    np.testing.assert_array_equal(status == STATUS_CABLE_LENGTH, inside & too_long)
    np.testing.assert_array_equal(status == STATUS_EVALUATED, inside & ~too_long)
    assert (status == STATUS_CABLE_LENGTH).sum() > 0
    assert np.all(wmap.margin.reshape(-1)[status != STATUS_EVALUATED] == -np.inf)
    # Files: NPZ round trip and one CSV row per pose.
    paths = wmap.save(tmp_path, 'w')
    back = WorkspaceMap.load(paths['npz'])
    np.testing.assert_array_equal(back.margin, wmap.margin)
    assert back.summary()['feasible_poses'] == wmap.summary()['feasible_poses']
    with open(paths['csv']) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 64
    assert sum(r['status'] == 'cable_length' for r in rows) == (status == STATUS_CABLE_LENGTH).sum()


def test_workspace_cli_json_matches_the_core(tmp_path, capsys):
    code = main(['workspace', 'paper_4rpr', '--grid', '6', '6', '--orientations', '0', '0.3', '--required',
                 *map(str, BOX[0] + BOX[1]), '--sliders', 'optimal', '--budget', '200', '--out', str(tmp_path),
                 '--quiet', '--json'])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 6, 6, [0.0, 0.3])
    fixed = sweep_workspace(robot, g, required=BOX)
    assert out['maps']['fixed']['feasible_poses'] == fixed.summary()['feasible_poses']
    assert out['maps']['fixed']['union_area_m2'] == pytest.approx(fixed.union_area())
    assert out['comparison']['union_area_m2']['gain'] >= 0
    assert (tmp_path / 'workspace_optimal.npz').is_file() and (tmp_path / 'workspace_paper_4rpr_optimal.png').is_file()
    assert main(['workspace', 'paper_4rpr', '--grid', '0', '3', '--quiet', '--no-plots', '--out', str(tmp_path)]) == 2
