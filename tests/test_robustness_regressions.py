"""Regression tests for robustness bugs found by the bad-input / property tests.

Each docstring states the input and what used to happen; the assertion is the fixed behaviour.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rcdpr_ros.cli import main as rcdpr_main
from rcdpr_ros.core import aws, kinematics, sim, wrench
from rcdpr_ros.core.allocation import (SOLVERS, STATUS_OPTIMAL, AllocationProblem, TensionAllocator, allocate,
                                       allocation_problem)
from rcdpr_ros.core.errors import ConfigError, InputError, RcdprError
from rcdpr_ros.core.robot import load_robot

ROBOT = load_robot('lab_4prpr')
NAN = math.nan


# --- allocation.py -----------------------------------------------------------------------------------

def test_solve_fast_with_lower_above_upper_after_a_warm_solve_raises():
    """TensionAllocator.solve_fast: after one good solve, lower = upper + 1 returns x = upper with status
    'optimal' (the warm DAQP model accepts inconsistent bounds, the clip then pins x to upper, and the
    hot path does not check the residual); the docstring promises InputError like AllocationProblem."""
    jac = wrench.wrench_jacobian(ROBOT, np.array([0.1, -0.05, 0.1]))
    allocator = TensionAllocator()
    args = dict(matrix=jac.matrix, wrench=np.array([1.0, -2.0, 0.1]), lower=jac.lower, upper=jac.upper, n_cables=4,
                equality_matrix=jac.equality_matrix, equality_rhs=np.zeros(4))
    assert allocator.solve_fast(**args)[1] == STATUS_OPTIMAL
    args['lower'] = jac.upper + 1.0
    with pytest.raises(InputError):
        x, status = allocator.solve_fast(**args)
        print('returned', x, status, 'wrench error', jac.matrix @ x - args['wrench'])


@pytest.mark.parametrize('solver', SOLVERS)
def test_solve_fast_without_equality_rhs_keeps_the_slider_rows(solver):
    """TensionAllocator.solve_fast(J, 0, lo, hi, 4, E, equality_rhs=None) on paper_4prpr at home (slider rows
    given, rhs omitted): None was copied into the solver buffers as NaN, the rows were ignored and the
    NaN residual passed the acceptance check (`norm > tol` is False for NaN), so every solver returned
    'optimal' with all tensions 0.5 N and slider forces 0: balance residual 0.29 N per slider (the
    carriages would be dragged). Expected: None means zeros, like AllocationProblem."""
    robot = load_robot('paper_4prpr')
    jac = wrench.wrench_jacobian(robot, np.zeros(3))
    for warm in (False, True):
        allocator = TensionAllocator(solver)
        if warm:
            allocator.solve_fast(jac.matrix, np.zeros(3), jac.lower, jac.upper, 4, jac.equality_matrix, np.zeros(4))
            allocator.reset()
        x, status = allocator.solve_fast(jac.matrix, np.zeros(3), jac.lower, jac.upper, 4, jac.equality_matrix, None)
        assert status == STATUS_OPTIMAL
        assert np.max(np.abs(jac.equality_matrix @ x)) <= 1e-12
        assert np.max(np.abs(jac.matrix @ x)) <= 1e-12
        ref = allocate(AllocationProblem(matrix=jac.matrix, wrench=np.zeros(3), lower=jac.lower, upper=jac.upper,
                                         n_cables=4, equality_matrix=jac.equality_matrix))
        np.testing.assert_allclose(x, ref.x, atol=1e-8)


@pytest.mark.parametrize('solver', SOLVERS)
@pytest.mark.parametrize('bad', ['lower', 'upper'])
def test_solve_fast_refuses_infinite_bounds(solver, bad):
    """TensionAllocator().solve_fast(...) on paper_4prpr at home with the slider-force lower bounds -inf:
    DAQP reads them as 'unbounded' and the answer came back 'optimal' (slider forces at +-0.1 N, tensions
    0.17 N), although the contract says finite bounds. Expected: InputError naming the bound, also after
    a warm solve."""
    robot = load_robot('paper_4prpr')
    jac = wrench.wrench_jacobian(robot, np.zeros(3))
    lower, upper = jac.lower.copy(), jac.upper.copy()
    if bad == 'lower':
        lower[4:] = -np.inf
    else:
        upper[:4] = np.inf
    for warm in (False, True):
        allocator = TensionAllocator(solver)
        if warm:
            allocator.solve_fast(jac.matrix, np.zeros(3), jac.lower, jac.upper, 4, jac.equality_matrix, np.zeros(4))
        with pytest.raises(InputError, match=bad):
            allocator.solve_fast(jac.matrix, np.zeros(3), lower, upper, 4, jac.equality_matrix, np.zeros(4))
        # valid bounds again: solved normally
        assert allocator.solve_fast(jac.matrix, np.zeros(3), jac.lower, jac.upper, 4, jac.equality_matrix,
                                    np.zeros(4))[1] == STATUS_OPTIMAL


@pytest.mark.parametrize('status, formulation', [('locked', 'statics'), ('passive', 'statics'),
                                                 ('active', 'paper')])
def test_slider_accel_that_cannot_be_honoured_is_refused(status, formulation):
    """allocation_problem(paper_4prpr with slider1 locked, ..., slider_accel=[1, 0, 0, 0]): the request was
    dropped (equality rhs all zero) and the allocation reported 'optimal', as if slider1 would accelerate;
    the same for a passive slider and for the 'paper' formulation (no slider rows at all), and in
    `rcdpr allocate --slider-accel` / `rcdpr aws --slider-accel`. Expected: InputError naming
    slider_accel[0] and why."""
    robot = load_robot('paper_4prpr').with_slider_status({'slider1': status})
    why = {'locked': 'locked', 'passive': 'passive', 'active': 'paper'}[status]
    with pytest.raises(InputError, match=rf'slider_accel\[0\] = 1.0 .*{why}'):
        allocation_problem(robot, np.zeros(3), None, np.zeros(3), formulation=formulation, slider_accel=[1.0, 0, 0, 0])
    jac = wrench.wrench_jacobian(robot, np.zeros(3), formulation=formulation)
    with pytest.raises(InputError, match=r'slider_accel\[0\]'):
        AllocationProblem.from_jacobian(jac, np.zeros(3), slider_accel=[1.0, 0, 0, 0])
    with pytest.raises(InputError, match=r'slider_accel\[0\]'):
        aws.aws_generators(robot, np.zeros(3), formulation=formulation, slider_accel=[1.0, 0, 0, 0])
    # zero accelerations and the active sliders' entries are still accepted
    problem = allocation_problem(robot, np.zeros(3), None, np.zeros(3), formulation=formulation,
                                 slider_accel=[0.0, 0.0, 0.0, 0.0] if formulation == 'paper' else [0.0, 0.5, 0, 0])
    assert allocate(problem).status == STATUS_OPTIMAL
    assert rcdpr_main(['allocate', 'paper_4prpr', '--pose', '0', '0', '0', '--wrench', '0', '0', '0',
                       '--formulation', 'paper', '--slider-accel', '1', '0', '0', '0']) == 2


def test_locked_slider_accel_on_the_cli_is_an_error(capsys):
    """`rcdpr aws paper_4rpr --pose 0 0 0 --slider-accel 1 0 0 0` (every slider of paper_4rpr is locked):
    printed the AWS as if the acceleration were possible. Expected: exit 2, one line naming slider_accel[0]."""
    assert rcdpr_main(['aws', 'paper_4rpr', '--pose', '0', '0', '0', '--slider-accel', '1', '0', '0', '0']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'slider_accel[0]' in err and 'locked' in err


def test_osqp_solver_does_not_stall_on_a_robot_problem():
    """allocate(problem, 'osqp') on paper_4prpr statics at pose (-0.0529, 0.0247, -0.1067), sliders
    (0.3673, -0.4221, -0.3154, 0.4533), wrench (0.0564, -0.3691, 0.109) (feasible): OSQP's timing-based
    step-size adaptation left it at max_iter = 50000 with primal residual 6e-2, so 'osqp' silently fell
    back to DAQP ('osqp: failed; fallback to daqp'). Expected: OSQP itself solves it (fixed rho
    update interval), matching DAQP."""
    robot = load_robot('paper_4prpr')
    problem = allocation_problem(robot, [-0.0529, 0.0247, -0.1067], [0.3673, -0.4221, -0.3154, 0.4533],
                                 [0.0564, -0.3691, 0.109])
    res = allocate(problem, 'osqp')
    assert (res.solver, res.status, res.message) == ('osqp', STATUS_OPTIMAL, '')
    np.testing.assert_allclose(res.x, allocate(problem).x, atol=1e-8)


# --- aws.py ------------------------------------------------------------------------------------------

def test_wrench_closure_is_false_when_an_actuator_interval_is_empty():
    """aws.wrench_closure(W, lo, hi) with the four paper_4rpr cable columns (closure) plus a fifth column
    whose interval is empty (lower 1 > upper 0.5): closure_bounds mapped the empty interval to [0, 0],
    the column dropped out and closure came back True, although no wrench at all is available
    (capacity margin -inf). Expected: False wherever some lower > upper, per configuration of a batch."""
    mats, lo, hi, _ = aws.aws_generators(load_robot('paper_4rpr'), np.zeros(3))
    assert aws.wrench_closure(mats, lo, hi)
    w = np.hstack([mats, mats[:, :1]])
    lo5, hi5 = np.append(lo, 1.0), np.append(hi, 0.5)
    assert aws.capacity_margin(w, lo5, hi5) == -np.inf
    assert not aws.wrench_closure(w, lo5, hi5)
    batch = aws.wrench_closure(np.stack([w, w]), np.stack([lo5, np.append(lo, 0.0)]),
                               np.stack([hi5, np.append(hi, 1.0)]))
    assert batch.tolist() == [False, True]


@pytest.mark.parametrize('kwargs, field', [
    ({'sliders': [0.1, 0.2]}, 'sliders'),       # was: numpy broadcast ValueError
    ({'sliders': [0.1]}, 'sliders'),            # was: silently broadcast to every slider
    ({'phi_range': (0.5, -0.5)}, 'phi_range'),  # was: the reversed interval [[0.3965, -0.3965]]
    ({'phi_range': (0.0, np.nan)}, 'phi_range'),
    ({'samples': 1}, 'samples'),                # was: [] (no closure) although closure holds at phi = 0
    ({'tol': 0.0}, 'tol'),
])
def test_closure_intervals_validates_its_fields(kwargs, field):
    """aws.closure_intervals(paper_4prpr, [0, 0], ...): sliders=[0.1, 0.2] raised a raw numpy broadcast
    ValueError and sliders=[0.1] was broadcast to all four sliders; phi_range=(0.5, -0.5) returned the
    reversed interval [[0.3965, -0.3965]]; samples=1 returned [] (no closure). Expected: InputError naming
    the field."""
    with pytest.raises(InputError, match=field):
        aws.closure_intervals(load_robot('paper_4prpr'), [0.0, 0.0], **kwargs)


# --- limits of a configuration -----------------------------------------------------------------------

def test_configurations_outside_the_limits_are_reported_not_refused(capsys):
    """`rcdpr aws paper_4prpr --pose 0 0 0 --sliders 3 -0.5 -0.5 0.5` (slider1 3 m along a rail spanning
    -0.5..0.5 m) and `--pose 2 0 0` (platform outside the 1 m frame) were evaluated silently, the
    latter reporting feasible true. Expected: still evaluated (the sweeps rely on it), with
    within_limits false, limit_problems naming the field and value, and a warning on stderr."""
    robot = load_robot('paper_4prpr')
    assert kinematics.limit_problems(robot, np.zeros(3)) == []
    problems = kinematics.limit_problems(robot, np.zeros(3), [3.0, -0.5, -0.5, 0.5])
    assert any(p.startswith('sliders[0] (slider1) = 3 m') for p in problems)
    problems = kinematics.limit_problems(robot, [2.0, 0.0, 0.0])
    assert any(p.startswith('pose = [2.0, 0.0, 0.0]: platform corner') for p in problems)
    assert any(p.startswith('cable length cable2 =') for p in problems)
    for argv, where in ((['aws', 'paper_4prpr', '--pose', '0', '0', '0', '--sliders', '3', '-0.5', '-0.5', '0.5'],
                         'sliders[0]'),
                        (['aws', 'paper_4prpr', '--pose', '2', '0', '0'], 'platform corner'),
                        (['allocate', 'paper_4prpr', '--pose', '2', '0', '0', '--wrench', '0', '0', '0'],
                         'platform corner'),
                        (['jacobian', 'paper_4prpr', '--pose', '2', '0', '0'], 'platform corner')):
        code = rcdpr_main(argv + ['--json'])
        captured = capsys.readouterr()
        out = json.loads(captured.out)
        assert code in (0, 1) and out['within_limits'] is False, argv
        assert any(where in p for p in out['limit_problems'])
        assert f'rcdpr {argv[0]}: warning:' in captured.err and where in captured.err
    assert rcdpr_main(['aws', 'paper_4prpr', '--pose', '0', '0', '0', '--json']) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)['within_limits'] is True and captured.err == ''


# --- sim.py ------------------------------------------------------------------------------------------

@pytest.mark.parametrize('dt', [NAN, 0.0, -1e-3])
def test_sim_step_rejects_a_bad_time_step(dt):
    """sim.step(dt=nan) returns a state full of NaN; dt = -1e-3 gives NaN in the pose."""
    with pytest.raises(InputError, match='dt'):
        with np.errstate(all='ignore'):
            sim.step(ROBOT, sim.SimState.at_rest(ROBOT), sim.SimCommand.hold(ROBOT, sim.SimParameters()), dt)


@pytest.mark.parametrize('kwargs', [{'dt': 'x'}, {'winch_time_constant': 'x'}, {'hold_tension': 'x'}])
def test_sim_parameters_of_the_wrong_type_are_config_errors(kwargs):
    """SimParameters(dt='x'): ValueError; hold_tension='x': TypeError."""
    with pytest.raises(ConfigError, match=list(kwargs)[0]):
        sim.SimParameters(**kwargs)


def test_non_numeric_actuator_command_is_an_input_error():
    """RigSimulator.set_command('abc'): ValueError from np.asarray, not InputError."""
    with pytest.raises(RcdprError):
        sim.RigSimulator(ROBOT).set_command('abc')


@pytest.mark.parametrize('magnitude', [1e20, 1e100, 1e300])
def test_least_violation_keeps_slider_equilibrium_for_absurd_wrenches(magnitude):
    """TensionAllocator: for |w| >= ~1e20 N the least-violation answer comes from the BVLS fallback
    ('two_stage:lsq_linear_bvls+daqp'), which trades the slider-equilibrium rows against the wrench rows:
    equality residual 37 N on lab_4prpr at the centre (1e6 N keeps it at 5e-16 via 'daqp_eq'). The slider
    forces stay inside their limits but no longer balance their cables' rail pull: the carriages would be
    dragged. Expected: equilibrium rows exact on every path."""
    jac = wrench.wrench_jacobian(ROBOT, np.zeros(3))
    with np.errstate(all='ignore'):
        result = TensionAllocator().solve_safe(matrix=jac.matrix, wrench=np.array([magnitude, 0.0, 0.0]),
                                               lower=jac.lower, upper=jac.upper, n_cables=4,
                                               equality_matrix=jac.equality_matrix)
    assert result.residual.equality < 1e-9, (result.solver, result.residual)


def test_aws_summary_feasible_means_closure_for_the_zero_required_wrench():
    """`rcdpr aws paper_4rpr --pose 0 0 0.5`: margin -2.8e-17 (round-off around 0: slack cables give the
    zero wrench) reported "feasible": true although there is no wrench closure. Expected: feasible is
    false there, true inside the closure interval, and a required box keeps margin >= -tol."""
    from rcdpr_ros.core.aws import aws_summary
    robot = load_robot('paper_4rpr')
    outside = aws_summary(robot, np.array([0.0, 0.0, 0.5]))
    assert not outside.wrench_closure and not outside.feasible and abs(outside.capacity_margin) < 1e-12
    inside = aws_summary(robot, np.array([0.0, 0.0, 0.2]))
    assert inside.wrench_closure and inside.feasible
    box = np.array([[-0.01, -0.01, -0.001], [0.01, 0.01, 0.001]])
    assert aws_summary(robot, np.array([0.0, 0.0, 0.2]), required=box).feasible


# --- degenerate bounds ---------------------------------------------------------------------------------

def _degenerate_robot():
    """Six chains found by the property tests: two cables and the sliders' forces with zero-width limits
    (tension [0, 0], slider force [0, 0]), passive and active sliders on one rail."""
    from rcdpr_ros.core.robot import robot_from_dict
    top = {'origin': [0.0, 1.96875], 'travel': [-1.640625, 1.640625]}

    def chain(i, attach, tension, anchor=None, slider=None):
        cable = {'name': f'cable{i}', 'type': 'P', 'status': 'active', 'tension': tension, 'length': [1e-3, 70.0]}
        contact = {'name': f'contact{i}', 'type': 'R', 'status': 'passive', 'attachment': attach}
        if slider is None:
            joints = [{'name': f'pivot{i}', 'type': 'R', 'status': 'passive', 'anchor': anchor}, cable, contact]
        else:
            status, direction, home = slider
            s = {'name': f'slider{i}', 'type': 'P', 'status': status, 'force': [0.0, 0.0], 'mass': 1.0, 'damping': 0.0,
                 'rail': {'origin': top['origin'], 'direction': direction, 'travel': top['travel'], 'home': home}}
            joints = [s, {'name': f'pivot{i}', 'type': 'R', 'status': 'passive'}, cable, contact]
        return {'name': f'chain{i}', 'joints': joints}
    raw = {'name': 'degenerate', 'frame': {'width': 3.28125, 'height': 3.9375},
           'platform': {'width': 0.8203125, 'height': 0.39990234375, 'mass': 1.0}, 'gravity': [0.0, 0.0],
           'chains': [chain(0, [0.0, 0.16246033], [0.0, 1.0], anchor=[0.0, -1.96875]),
                      chain(1, [0.0, 0.05857944], [0.0, 1.0], anchor=[-1.640625, 0.0]),
                      chain(2, [0.41015625, 0.0], [0.0, 0.0], slider=('passive', [1.0, 0.0], 1.4765625)),
                      chain(3, [0.30761719, 0.0], [0.0, 0.0], slider=('active', [1.0, 0.0], 0.73828125)),
                      chain(4, [0.20507812, 0.09997559], [0.0, 14.0], slider=('active', [-1.0, 0.0], 1.4765625)),
                      chain(5, [0.0, 0.0], [0.0, 1.0], slider=('passive', [1.0, 0.0], 0.0))]}
    return robot_from_dict(raw)


def test_feasible_requests_with_zero_width_bounds_are_solved_exactly():
    """Feasible requests x_true -> (J x_true, E x_true) on the degenerate robot at pose (0, 0.531, 0.297):
    78 of 800 solves came back 'infeasible_least_violation' (DAQP called the degenerate QP infeasible and
    the least-squares stage left 5e-7). Expected: optimal, residual ~0, inside the bounds."""
    robot = _degenerate_robot()
    pose, sliders = np.array([0.0, 0.53063965, 0.296875]), np.array([0.0, 0.0, 0.0, -1.43554688])
    rng = np.random.default_rng(7)
    for frame in ('platform', 'world'):
        jac = wrench.wrench_jacobian(robot, pose, sliders, frame=frame)
        for _ in range(60):
            x_true = jac.lower + rng.random(jac.matrix.shape[1]) * (jac.upper - jac.lower)
            allocator = TensionAllocator()
            for attempt in range(2):
                result = allocator.solve_safe(matrix=jac.matrix, wrench=jac.matrix @ x_true, lower=jac.lower,
                                              upper=jac.upper, n_cables=robot.n_cables,
                                              equality_matrix=jac.equality_matrix,
                                              equality_rhs=jac.equality_matrix @ x_true)
                assert result.status == STATUS_OPTIMAL, (frame, attempt, result.message)
                assert result.residual.wrench < 1e-9 and result.residual.equality < 1e-9
                assert np.all(result.x >= jac.lower) and np.all(result.x <= jac.upper)
