"""``rcdpr jacobian``, ``rcdpr aws`` and ``rcdpr closure``: JSON output consistent with the core."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rcdpr_ros.cli import main
from rcdpr_ros.core import aws
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import wrench_jacobian

PAPER_ROBOTS = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr')


def run_json(capsys, *argv):
    code = main([str(a) for a in argv] + ['--json'])
    out = capsys.readouterr().out
    assert code == 0, out
    return json.loads(out)


@pytest.mark.parametrize('name', PAPER_ROBOTS)
@pytest.mark.parametrize('formulation', ['statics', 'paper'])
def test_jacobian_json(capsys, name, formulation):
    pose = [0.03, -0.02, 0.15]
    for frame in ('platform', 'world'):
        out = run_json(capsys, 'jacobian', name, '--pose', *pose, '--formulation', formulation, '--frame', frame)
        jac = wrench_jacobian(load_robot(name), pose, formulation=formulation, frame=frame)
        assert out['rows'] == ['fx', 'fy', 'mz']
        assert out['columns'] == list(load_robot(name).actuator_names)
        assert np.allclose(out['matrix'], jac.matrix, rtol=0, atol=1e-15)
        assert (out['formulation'], out['frame'], out['robot']) == (formulation, frame, name)
        assert out['equality_rows'] == list(jac.equality_names)
        assert np.allclose(np.reshape(out['equality_matrix'], jac.equality_matrix.shape), jac.equality_matrix)
        assert out['lower'] == jac.lower.tolist() and out['upper'] == jac.upper.tolist()
        assert out['sliders'] == load_robot(name).slider_home.tolist()


def test_jacobian_with_sliders_and_table(capsys):
    sliders = [0.2, -0.3, -0.1, 0.4]
    out = run_json(capsys, 'jacobian', 'paper_4prpr', '--pose', 0, 0, 0, '--sliders', *sliders)
    assert np.allclose(out['matrix'], wrench_jacobian(load_robot('paper_4prpr'), [0, 0, 0], sliders).matrix)
    assert out['equality_rows'] == ['active:slider1', 'active:slider2', 'active:slider3', 'active:slider4']
    assert main(['jacobian', 'paper_4prpr', '--pose', '0', '0', '0']) == 0
    text = capsys.readouterr().out
    assert 'cable1' in text and 'active:slider4' in text and 'statics, platform frame' in text


@pytest.mark.parametrize('name', PAPER_ROBOTS)
@pytest.mark.parametrize('formulation', ['statics', 'paper'])
def test_aws_json(capsys, name, formulation):
    robot = load_robot(name)
    for phi in (-0.35, 0.0, 0.35):
        out = run_json(capsys, 'aws', name, '--pose', 0, 0, phi, '--formulation', formulation)
        poly = aws.available_wrench_set(robot, [0, 0, phi], formulation=formulation)
        margin = float(aws.robot_capacity_margin(robot, [0, 0, phi], formulation=formulation))
        assert out['capacity_margin'] == pytest.approx(margin, abs=1e-14)
        assert out['capacity_margin'] == pytest.approx(poly.capacity_margin(), abs=1e-12)
        assert out['images'] == poly.n_images and out['hull_vertices'] == poly.n_hull_vertices
        assert out['internal_vertices'] == poly.n_internal_vertices and out['facets'] == poly.A.shape[0]
        assert out['volume'] == pytest.approx(poly.volume, rel=1e-12)
        assert out['wrench_closure'] is bool(aws.robot_wrench_closure(robot, [0, 0, phi], formulation=formulation))
        assert out['feasible'] is (margin >= 0)
        assert out['actuators'] == list(poly.names)
        assert out['required'] == {'center': [0.0, 0.0, 0.0], 'half_widths': [0.0, 0.0, 0.0]}


def test_aws_required_sets(capsys):
    robot = load_robot('paper_4rpr')
    out = run_json(capsys, 'aws', 'paper_4rpr', '--pose', 0, 0, 0.1, '--required', 0.1, -0.2, 0.05)
    assert out['capacity_margin'] == pytest.approx(float(aws.robot_capacity_margin(
        robot, [0, 0, 0.1], required=[0.1, -0.2, 0.05])), abs=1e-14)
    box = [-0.05, -0.05, -0.01, 0.05, 0.05, 0.01]
    out = run_json(capsys, 'aws', 'paper_4rpr', '--pose', 0, 0, 0.1, '--required-box', *box, '--vertices')
    expected = float(aws.robot_capacity_margin(robot, [0, 0, 0.1], required=np.reshape(box, (2, 3))))
    assert out['capacity_margin'] == pytest.approx(expected, abs=1e-14)
    assert out['required']['half_widths'] == pytest.approx([0.05, 0.05, 0.01])
    assert len(out['vertices']) == 14 and len(out['facet_normals']) == len(out['facet_offsets']) == 12
    # An infeasible request and an empty AWS (JSON null margin).
    out = run_json(capsys, 'aws', 'paper_4rpr', '--pose', 0, 0, 0, '--required', 0, 0, 1.0)
    assert out['capacity_margin'] < 0 and out['feasible'] is False
    out = run_json(capsys, 'aws', 'lab_4prpr', '--pose', 0, 0, 0, '--sliders', 0.9, -0.9, -0.9, 0.9,
                   '--formulation', 'statics', '--slider-accel', 100, 0, 0, 0)
    assert out['capacity_margin'] is None and out['empty'] is True and out['feasible'] is False
    # Effective bounds [inf, -inf] come out as nulls (JSON has no infinities).
    code = main(['aws', 'lab_4prpr', '--pose', '0.75', '0', '0', '--slider-accel', '100', '0', '0', '0', '--json'])
    text = capsys.readouterr().out
    assert code == 0 and 'Infinity' not in text and 'NaN' not in text
    out = json.loads(text)
    assert out['lower'][0] is None and out['upper'][0] is None and out['centroid'] is None
    assert out['images'] == 0 and out['capacity_margin'] is None


@pytest.mark.parametrize('name', PAPER_ROBOTS)
@pytest.mark.parametrize('formulation', ['statics', 'paper'])
def test_closure_json(capsys, name, formulation):
    out = run_json(capsys, 'closure', name, '--position', 0, 0, '--formulation', formulation)
    expected = aws.closure_intervals(load_robot(name), [0.0, 0.0], formulation=formulation)
    assert out['intervals'] == expected
    if formulation == 'statics':
        assert out['intervals'] == [pytest.approx([-0.3960815, 0.3960815], abs=1e-6)]
    assert out['robot'] == name and out['formulation'] == formulation


def test_closure_options_and_text(capsys):
    out = run_json(capsys, 'closure', 'paper_4rpr', '--position', 0.1, 0.05, '--phi-range', -1, 1,
                   '--samples', 101)
    expected = aws.closure_intervals(load_robot('paper_4rpr'), [0.1, 0.05], phi_range=(-1, 1), samples=101)
    assert out['intervals'] == expected and out['phi_range'] == [-1.0, 1.0]
    assert main(['closure', 'paper_4rpr', '--position', '0', '0']) == 0
    assert 'closure for phi in [-0.396081, 0.396081] rad' in capsys.readouterr().out
    # Outside the closure interval only: none.
    assert main(['closure', 'paper_4rpr', '--position', '0', '0', '--phi-range', '0.5', '1.0']) == 0
    assert 'no wrench closure' in capsys.readouterr().out


def test_errors_exit_2_with_one_line(capsys):
    for argv in (['aws', 'no_such_robot', '--pose', '0', '0', '0'],
                 ['jacobian', 'paper_4rpr', '--pose', '0', '0', '0', '--sliders', '0.1'],
                 ['aws', 'paper_4rpr', '--pose', '0', '0', '0', '--required-box', '1', '0', '0', '0', '0', '0'],
                 ['closure', 'paper_4rpr', '--position', '0', '0', '--phi-range', '1', '-1'],
                 ['jacobian', 'paper_4rpr', '--pose', '0.305', '0.42', '0']):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith(f'rcdpr {argv[0]}: error:') and '\n' not in err, err


def test_text_output_and_the_module_entry_point(capsys):
    assert main(['aws', 'paper_3rpr_1prpr', '--pose', '0', '0', '0.4', '--formulation', 'paper']) == 0
    text = capsys.readouterr().out
    assert 'capacity margin' in text and '32 images' in text and 'slider1 [-0.1, 0.1]' in text
    proc = subprocess.run([sys.executable, '-m', 'rcdpr_ros.cli', 'closure', 'paper_4rpr', '--position', '0', '0',
                           '--json'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['intervals'][0] == pytest.approx([-0.3960815, 0.3960815], abs=1e-6)
