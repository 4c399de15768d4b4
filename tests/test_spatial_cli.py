"""``rcdpr jacobian | aws | allocate | workspace | plan | convert`` on spatial robots and WireX files."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from rcdpr_ros.cli import main
from rcdpr_ros.core import spatial_statics as ss
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.se3 import matrix_to_quaternion, rotvec_to_matrix
from rcdpr_ros.core.spatial import spatial_robot_from_dict
from rcdpr_ros.core.wirex import wirex_search_dir

POSE = [0.3, -0.2, 1.1, 0.05, -0.05, 0.05]


def run(capsys, *argv, code=0):
    rc = main([str(a) for a in argv])
    captured = capsys.readouterr()
    assert rc == code, captured.err + captured.out
    return captured


def run_json(capsys, *argv, code=0):
    return json.loads(run(capsys, *argv, '--json', code=code).out)


def test_jacobian_json_is_the_6xn_matrix(capsys):
    out = run_json(capsys, 'jacobian', 'spatial_8prpr', '--pose', *POSE)
    robot = load_robot('spatial_8prpr')
    jac = ss.spatial_wrench_jacobian(robot, POSE)
    assert out['rows'] == ['fx', 'fy', 'fz', 'mx', 'my', 'mz'] and out['columns'] == list(robot.actuator_names)
    np.testing.assert_allclose(out['matrix'], jac.matrix)
    np.testing.assert_allclose(out['equality_matrix'], jac.equality_matrix)
    assert out['frame'] == 'world' and out['within_limits'] and len(out['lengths']) == 8


def test_quaternion_pose_equals_rotation_vector(capsys):
    q = matrix_to_quaternion(rotvec_to_matrix(POSE[3:]))
    a = run_json(capsys, 'jacobian', 'ipanema_8', '--pose', *POSE)
    b = run_json(capsys, 'jacobian', 'ipanema_8', '--pose', *POSE[:3], '--quaternion', *q)
    np.testing.assert_allclose(a['matrix'], b['matrix'], atol=1e-12)


def test_aws_json_keys_and_no_hull_volume(capsys):
    out = run_json(capsys, 'aws', 'ipanema_8', '--pose', 0, 0, 1, 0, 0, 0)
    margin = float(ss.spatial_capacity_margin(load_robot('ipanema_8'), [0, 0, 1, 0, 0, 0]))
    assert out['capacity_margin'] == pytest.approx(margin)
    assert out['feasible'] and out['wrench_closure'] and out['volume'] is None
    assert 'no 6D hull volume' in out['volume_note'] and len(out['columns']) == 8
    text = run(capsys, 'aws', 'ipanema_8', '--pose', 0, 0, 1, 0, 0, 0).out
    assert 'no 6D hull volume' in text
    box = run_json(capsys, 'aws', 'ipanema_8', '--pose', 0, 0, 1, 0, 0, 0, '--required-box',
                   *([-1] * 6 + [1] * 6))
    assert box['capacity_margin'] < out['capacity_margin']


def test_allocate_holds_the_platform(capsys):
    robot = load_robot('spatial_8prpr')
    wrench = (-ss.gravity_wrench(robot, POSE)).tolist()
    out = run_json(capsys, 'allocate', 'spatial_8prpr', '--pose', *POSE, '--wrench', *wrench)
    assert out['status'] == 'optimal' and len(out['tensions']) == 8 and len(out['slider_forces']) == 8
    np.testing.assert_allclose(out['achieved_wrench'], wrench, atol=1e-6)
    bad = run_json(capsys, 'allocate', 'ipanema_8', '--pose', *POSE, '--wrench', 0, 0, 1e5, 0, 0, 0, code=1)
    assert bad['status'] != 'optimal'


@pytest.mark.parametrize('argv, message', [
    (['jacobian', 'ipanema_8', '--pose', 0, 0, 1], 'a spatial robot takes X Y Z RX RY RZ'),
    (['jacobian', 'paper_4prpr', '--pose', 0, 0, 0, 0, 0, 0], 'a planar robot takes 3 numbers'),
    (['jacobian', 'paper_4prpr', '--pose', 0, 0, 0, '--quaternion', 0, 0, 0, 1], 'only for spatial robots'),
    (['allocate', 'ipanema_8', '--pose', *POSE, '--wrench', 0, 0, 1], 'FX FY FZ MX MY MZ'),
    (['allocate', 'paper_4prpr', '--pose', 0, 0, 0, '--wrench', 0, 0, 0, 0, 0, 0], '--wrench: a planar robot'),
    (['aws', 'ipanema_8', '--pose', *POSE, '--formulation', 'paper'], 'not unique in 6D'),
    (['jacobian', 'ipanema_8', '--pose', 0, 0, 1, '--quaternion', 0, 0, 0, 0], 'zero quaternion'),
])
def test_bad_spatial_input_exits_2_naming_the_option(capsys, argv, message):
    err = run(capsys, *argv, code=2).err
    assert message in err


def test_wcrfx_path_and_convert(capsys, tmp_path):
    path = wirex_search_dir() / 'IPAnema.wcrfx'
    out = run_json(capsys, 'aws', path, '--pose', 0, 0, 1, 0, 0, 0)
    assert out['robot'] == 'IPAnema' and out['wrench_closure']
    target = tmp_path / 'ipa.yaml'
    run(capsys, 'convert', path, '--out', target)
    robot = spatial_robot_from_dict(yaml.safe_load(target.read_text()), 'ipa')
    assert robot.n_cables == 8 and robot.has_pulleys
    again = run_json(capsys, 'aws', target, '--pose', 0, 0, 1, 0, 0, 0)
    assert again['capacity_margin'] == pytest.approx(out['capacity_margin'])
    err = run(capsys, 'convert', wirex_search_dir() / 'HRPCables.wcrfx', '--out', tmp_path / 'x.yaml', code=2).err
    assert "winch type 'IPAnema-Winde' is not defined" in err


def test_plan_and_workspace_show_what_the_rails_buy(capsys, tmp_path):
    plan = run_json(capsys, 'plan', 'spatial_8prpr', '--pose', 1.5, 1.0, 1.5, 0, 0, 0, '--budget', 128)
    assert plan['reached'] and plan['capacity_margin'] > plan['start_margin'] and plan['evaluations'] == 128
    out = run_json(capsys, 'workspace', 'spatial_8prpr', '--grid3', 3, 2, 2, '--sliders', 'optimal',
                   '--budget', 24, '--out', tmp_path, '--quiet')
    fixed, optimal = out['maps']['fixed'], out['maps']['optimal']
    assert fixed['poses'] == optimal['poses'] == 12
    assert optimal['feasible_poses'] >= fixed['feasible_poses']
    assert out['comparison']['union_volume_m3']['gain'] >= 0
    data = np.load(tmp_path / 'workspace_optimal.npz')
    assert data['margins'].shape == (12,) and data['sliders'].shape == (12, 8)


@pytest.mark.parametrize('argv, message', [
    (['closure', 'ipanema_8', '--position', 0, 0], 'this computation is planar'),
])
def test_planar_only_commands_refuse_spatial_robots(capsys, argv, message):
    assert message in run(capsys, *argv, code=2).err
