"""``rcdpr allocate``: JSON output, exit codes and errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rcdpr_ros.cli import main
from rcdpr_ros.core.allocation import allocate, allocation_problem
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import wrench_jacobian


def run_json(capsys, *argv):
    code = main(['allocate', *argv, '--json'])
    return code, json.loads(capsys.readouterr().out)


def test_json_output_matches_the_core(capsys):
    code, out = run_json(capsys, 'lab_4prpr', '--pose', '0.1', '0', '0.05', '--wrench', '10', '5', '0.5')
    assert code == 0
    for key in ('tensions', 'slider_forces', 'achieved_wrench', 'residual', 'status', 'solver', 'columns',
                'solve_time'):
        assert key in out
    assert out['status'] == 'optimal' and out['solver'] == 'daqp'
    assert out['columns'][:4] == ['cable1', 'cable2', 'cable3', 'cable4'] and len(out['slider_forces']) == 4
    ref = allocate(allocation_problem(load_robot('lab_4prpr'), [0.1, 0.0, 0.05], None, [10.0, 5.0, 0.5]))
    np.testing.assert_allclose(out['tensions'], ref.tensions, atol=1e-10)
    np.testing.assert_allclose(out['achieved_wrench'], [10.0, 5.0, 0.5], atol=1e-9)
    assert out['residual']['wrench'] <= 1e-9


def test_options_reach_the_problem(capsys):
    code, out = run_json(capsys, 'paper_4prpr', '--pose', '0', '0', '0', '--wrench', '0.3', '0', '0',
                         '--formulation', 'paper', '--frame', 'world', '--solver', 'quadprog',
                         '--sliders', '0.4', '-0.4', '-0.4', '0.4')
    assert code == 0 and out['solver'] == 'quadprog' and out['formulation'] == 'paper'
    code, out = run_json(capsys, 'paper_4prpr', '--pose', '0', '0', '0', '--wrench', '0', '0', '0',
                         '--slider-accel', '0.5', '0', '0', '0', '--tension-reference', '0.05')
    robot = load_robot('paper_4prpr')
    c = wrench_jacobian(robot, [0.0, 0.0, 0.0]).geometry.rail_projection
    assert code == 0 and out['status'] == 'optimal'
    # slider1 accelerates: its force exceeds its cable's rail component by m * a, the others balance it
    forces, tensions = np.array(out['slider_forces']), np.array(out['tensions'])
    np.testing.assert_allclose(forces - c * tensions, robot.slider_mass * [0.5, 0.0, 0.0, 0.0], atol=1e-12)


def test_infeasible_wrench_exits_1_with_the_least_violation_answer(capsys):
    code, out = run_json(capsys, 'paper_4prpr', '--pose', '0', '0', '0', '--wrench', '5', '0', '0')
    assert code == 1
    assert out['status'] == 'infeasible_least_violation'
    assert all(0.0 <= t <= 1.0 for t in out['tensions'])
    assert all(-0.1 <= f <= 0.1 for f in out['slider_forces'])


@pytest.mark.parametrize('argv, match', [
    (['paper_4prpr', '--pose', '0', '0', '0', '--wrench', 'nan', '0', '0'], 'wrench'),
    (['no_such_robot', '--pose', '0', '0', '0', '--wrench', '0', '0', '0'], 'no_such_robot'),
    (['paper_4prpr', '--pose', '0', '0', '0', '--wrench', '0', '0', '0', '--solver', 'simplex'], 'solver'),
    (['paper_4prpr', '--pose', '0', '0', '0', '--wrench', '0', '0', '0', '--slider-accel', '1'], 'slider_accel'),
])
def test_invalid_input_is_one_line_and_exit_2(capsys, argv, match):
    assert main(['allocate', *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err


def test_text_output_lists_every_actuator(capsys):
    assert main(['allocate', 'paper_4rpr', '--pose', '0', '0', '0', '--wrench', '0', '0', '0']) == 0
    text = capsys.readouterr().out
    assert 'status optimal' in text
    for name in ('cable1', 'cable2', 'cable3', 'cable4'):
        assert name in text
