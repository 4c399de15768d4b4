"""NaN, inf, wrong shapes and wrong types into the public core functions: a typed error naming the argument,
never NaN out, never another exception type; the allocator's safe path answers in bounds whatever it gets."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from rcdpr_ros.core import aws, kinematics, lie, reconfiguration, sim, wrench
from rcdpr_ros.core.allocation import (STATUS_INFEASIBLE, STATUS_INVALID, STATUS_OPTIMAL, AllocationProblem,
                                       AllocationSettings, TensionAllocator, allocation_problem)
from rcdpr_ros.core.errors import ConfigError, GeometryError, InputError, KinematicsError, RcdprError
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict

ROBOT = load_robot('lab_4prpr')
MIXED = load_robot('paper_3rpr_1prpr')
NAN, INF = math.nan, math.inf
POSE = np.array([0.1, -0.05, 0.1])
SLIDERS = ROBOT.home_sliders()

BAD_POSES = {
    'nan': ([NAN, 0.0, 0.0], 'non-finite'),
    'inf': ([0.0, INF, 0.0], 'non-finite'),
    '-inf': ([0.0, 0.0, -INF], 'non-finite'),
    'short': ([0.0, 0.0], 'expected shape'),
    'long': ([0.0, 0.0, 0.0, 0.0], 'expected shape'),
    'scalar': (0.0, 'expected shape'),
    'none': (None, 'expected shape'),
    'text': ('abc', 'not numeric'),
    'ragged': ([[0.0, 0.0, 0.0], [0.0]], 'not numeric'),
    'object': (object(), 'not numeric'),
}

POSE_FUNCTIONS = {
    'cable_geometry': lambda p: kinematics.cable_geometry(ROBOT, p, SLIDERS),
    'cable_lengths': lambda p: kinematics.cable_lengths(ROBOT, p, SLIDERS),
    'length_jacobian': lambda p: kinematics.length_jacobian(ROBOT, p, SLIDERS),
    'slider_length_jacobian': lambda p: kinematics.slider_length_jacobian(ROBOT, p, SLIDERS),
    'inverse_kinematics': lambda p: kinematics.inverse_kinematics(ROBOT, p, SLIDERS),
    'wrench_matrix': lambda p: wrench.wrench_matrix(ROBOT, p, SLIDERS),
    'wrench_jacobian': lambda p: wrench.wrench_jacobian(ROBOT, p, SLIDERS),
    'wrench_jacobian_paper': lambda p: wrench.wrench_jacobian(ROBOT, p, SLIDERS, formulation='paper'),
    'aws_generators': lambda p: aws.aws_generators(ROBOT, p, SLIDERS),
    'robot_capacity_margin': lambda p: aws.robot_capacity_margin(ROBOT, p, SLIDERS),
    'robot_wrench_closure': lambda p: aws.robot_wrench_closure(ROBOT, p, SLIDERS),
    'available_wrench_set': lambda p: aws.available_wrench_set(ROBOT, p, SLIDERS),
    'aws_summary': lambda p: aws.aws_summary(ROBOT, p, SLIDERS),
    'allocation_problem': lambda p: allocation_problem(ROBOT, p, SLIDERS, [0.0, 0.0, 0.0]),
    'plan_sliders': lambda p: reconfiguration.plan_sliders(ROBOT, p, budget=50),
    'sim_state_at_rest': lambda p: sim.SimState.at_rest(ROBOT, p),
    'rig_simulator': lambda p: sim.RigSimulator(ROBOT, pose=p),
    'accommodation_report': lambda p: lie.accommodation_report(ROBOT, p, SLIDERS),
    'chain_model': lambda p: lie.chain_model(ROBOT, p, SLIDERS, 0),
    'fk_initial_pose': lambda p: kinematics.forward_kinematics(ROBOT, kinematics.cable_lengths(ROBOT, POSE, SLIDERS),
                                                               SLIDERS, initial_pose=p),
}
# Functions whose pose argument is named differently in the message.
POSE_ARGUMENT = {'fk_initial_pose': 'initial_pose'}


# (initial_pose=None means "start from the frame centre": not a bad value there)
POSE_CASES = [(f, b) for f in sorted(POSE_FUNCTIONS) for b in sorted(BAD_POSES)
              if not (f == 'fk_initial_pose' and b == 'none')]


@pytest.mark.parametrize('function, bad', POSE_CASES)
def test_bad_pose_raises_input_error_naming_the_pose(function, bad):
    value, problem = BAD_POSES[bad]
    with pytest.raises(InputError) as info:
        POSE_FUNCTIONS[function](value)
    message = str(info.value)
    assert message.startswith(POSE_ARGUMENT.get(function, 'pose') + ':'), message
    assert problem in message, message


BAD_SLIDERS = {
    'nan': ([NAN, 0.0, 0.0, 0.0], 'non-finite'),
    'inf': ([0.0, 0.0, INF, 0.0], 'non-finite'),
    'short': ([0.0, 0.0, 0.0], 'expected shape'),
    'text': (['a', 'b', 'c', 'd'], 'not numeric'),
}


@pytest.mark.parametrize('bad', sorted(BAD_SLIDERS))
@pytest.mark.parametrize('function', ['cable_geometry', 'wrench_jacobian', 'robot_capacity_margin', 'aws_summary',
                                      'allocation_problem', 'forward_kinematics', 'sim_state_at_rest'])
def test_bad_sliders_raise_input_error_naming_the_sliders(function, bad):
    value, problem = BAD_SLIDERS[bad]
    call = {
        'cable_geometry': lambda: kinematics.cable_geometry(ROBOT, POSE, value),
        'wrench_jacobian': lambda: wrench.wrench_jacobian(ROBOT, POSE, value),
        'robot_capacity_margin': lambda: aws.robot_capacity_margin(ROBOT, POSE, value),
        'aws_summary': lambda: aws.aws_summary(ROBOT, POSE, value),
        'allocation_problem': lambda: allocation_problem(ROBOT, POSE, value, [0.0, 0.0, 0.0]),
        'forward_kinematics': lambda: kinematics.forward_kinematics(ROBOT, kinematics.cable_lengths(ROBOT, POSE),
                                                                    value),
        'sim_state_at_rest': lambda: sim.SimState.at_rest(ROBOT, POSE, value),
    }[function]
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value).startswith('sliders:') and problem in str(info.value), str(info.value)


@pytest.mark.parametrize('lengths, problem', [
    ([NAN, 1.0, 1.0, 1.0], 'non-finite'), ([1.0, INF, 1.0, 1.0], 'non-finite'), ([1.0, 1.0, 1.0], 'expected shape'),
    ([1.0, -1.0, 1.0, 1.0], 'must be > 0'), ([1.0, 0.0, 1.0, 1.0], 'must be > 0'), ('abc', 'not numeric'),
    (np.ones((2, 4)), 'one set of lengths'),
])
def test_forward_kinematics_rejects_bad_lengths(lengths, problem):
    with pytest.raises(InputError) as info:
        kinematics.forward_kinematics(ROBOT, lengths)
    assert str(info.value).startswith('lengths:') and problem in str(info.value)


@pytest.mark.parametrize('lengths', [[0.1, 5.0, 0.1, 5.0], [1e6, 1e6, 1e6, 1e6], [1e300, 1e300, 1e300, 1e300],
                                     [1e-9, 1e-9, 1e-9, 1e-9]])
def test_forward_kinematics_on_impossible_lengths_raises_kinematics_error_with_a_finite_residual(lengths):
    with np.errstate(all='ignore'):
        with pytest.raises(KinematicsError) as info:
            kinematics.forward_kinematics(ROBOT, lengths)
    assert info.value.residual > 0 and info.value.iterations >= 0
    assert 'did not converge' in str(info.value)


def test_zero_length_cable_is_a_geometry_error_naming_the_cable():
    exit1 = ROBOT.rail_origins[:, 0] + ROBOT.slider_home[0] * ROBOT.rail_directions[:, 0]
    pose = np.r_[exit1 - ROBOT.attachments[:, 0], 0.0]
    with pytest.raises(GeometryError, match='cable1'):
        kinematics.cable_geometry(ROBOT, pose)
    with pytest.raises(GeometryError, match='cable1'):
        allocation_problem(ROBOT, pose, None, [0.0, 0.0, 0.0])


@pytest.mark.parametrize('call, argument', [
    (lambda: wrench.wrench_jacobian(ROBOT, POSE, frame='base'), 'frame'),
    (lambda: wrench.wrench_jacobian(ROBOT, POSE, formulation='dynamics'), 'formulation'),
    (lambda: wrench.wrench_matrix(ROBOT, POSE, frame='base'), 'frame'),
    (lambda: aws.robot_capacity_margin(ROBOT, POSE, formulation='dynamics'), 'formulation'),
    (lambda: aws.aws_summary(ROBOT, POSE, frame='base'), 'frame'),
    (lambda: allocation_problem(ROBOT, POSE, None, [0.0, 0.0, 0.0], frame='base'), 'frame'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, formulation='dynamics', budget=50), 'formulation'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, objective='fastest', budget=50), 'objective'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, budget=3), 'budget'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, movable=['slider9'], budget=50), 'movable'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, current_sliders=[NAN] * 4, budget=50), 'current_sliders'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, tolerance=NAN, budget=50), 'tolerance'),
    (lambda: reconfiguration.plan_sliders(ROBOT, POSE, min_gap=NAN, budget=50), 'min_gap'),
    (lambda: aws.robot_capacity_margin(ROBOT, POSE, required=[NAN, 0.0, 0.0]), 'required'),
    (lambda: aws.robot_capacity_margin(ROBOT, POSE, required=[INF, 0.0, 0.0]), 'required'),
    (lambda: aws.robot_capacity_margin(ROBOT, POSE, required=[0.0, 0.0]), 'required'),
    (lambda: aws.robot_capacity_margin(ROBOT, POSE, required=[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), 'required'),
    (lambda: aws.capacity_margin(np.full((3, 4), NAN), np.zeros(4), np.ones(4)), 'wrench_matrices'),
    (lambda: aws.capacity_margin(np.full((3, 4), INF), np.zeros(4), np.ones(4)), 'wrench_matrices'),
    (lambda: aws.capacity_margin(np.ones((2, 4)), np.zeros(4), np.ones(4)), 'wrench_matrices'),
    (lambda: aws.capacity_margin(np.eye(3, 4), np.full(4, NAN), np.ones(4)), 'lower/upper'),
    (lambda: aws.capacity_margin(np.eye(3, 4) + 0.1, np.zeros(4), np.full(4, INF)), 'lower/upper'),
    (lambda: aws.capacity_margin(np.eye(3, 4), np.zeros(3), np.ones(3)), 'lower/upper'),
    (lambda: aws.wrench_closure(np.full((3, 4), NAN), np.zeros(4), np.ones(4)), 'wrench_matrices'),
    (lambda: aws.polytope(np.full((3, 4), NAN), np.zeros(4), np.ones(4)), 'generators'),
    (lambda: aws.polytope(np.ones((3, 4)), np.full(4, NAN), np.ones(4)), 'lower'),
    (lambda: aws.polytope(np.ones((2, 4)), np.zeros(4), np.ones(4)), 'generators'),
    (lambda: aws.closure_intervals(ROBOT, [NAN, 0.0]), 'position'),
    (lambda: aws.closure_intervals(ROBOT, [0.0, 0.0, 0.0]), 'position'),
    (lambda: sim.RigSimulator(ROBOT).advance(NAN), 'duration'),
    (lambda: sim.RigSimulator(ROBOT).advance(INF), 'duration'),
    (lambda: sim.RigSimulator(ROBOT).advance(-1.0), 'duration'),
    (lambda: sim.SimState.at_rest(ROBOT, POSE, None, [NAN] * 4), 'tensions'),
    (lambda: sim.RigSimulator(ROBOT).set_command([NAN] * 8), 'actuator command[0] (cable1)'),
    (lambda: sim.RigSimulator(ROBOT).set_command([1.0] * 7 + [INF]), 'actuator command[7] (slider4)'),
    (lambda: sim.RigSimulator(ROBOT).set_command([1.0] * 3), 'actuator command'),
    (lambda: sim.RigSimulator(MIXED).set_command([1.0] * 8), 'actuator command'),
])
def test_bad_arguments_raise_input_error_naming_the_argument(call, argument):
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value).startswith(argument), str(info.value)


@pytest.mark.parametrize('call, field', [
    (lambda: sim.SimParameters(dt=NAN), 'dt'), (lambda: sim.SimParameters(dt=0.0), 'dt'),
    (lambda: sim.SimParameters(dt=-1e-3), 'dt'), (lambda: sim.SimParameters(winch_time_constant=-1.0), 'winch'),
    (lambda: sim.SimParameters(winch_time_constant=INF), 'winch'),
    (lambda: sim.SimParameters(winch_rate_limit=NAN), 'winch_rate_limit'),
    (lambda: sim.SimParameters(hold_tension=-1.0), 'hold_tension'),
    (lambda: sim.SimParameters(hold_tension=NAN), 'hold_tension'),
    (lambda: sim.SimParameters(command_timeout=INF), 'command_timeout'),
    (lambda: sim.SimParameters(command_timeout=0.0), 'command_timeout'),
    (lambda: AllocationSettings(tension_weight=NAN), 'AllocationSettings.tension_weight'),
    (lambda: AllocationSettings(tension_weight=0.0), 'AllocationSettings.tension_weight'),
    (lambda: AllocationSettings(slider_force_weight=-1.0), 'AllocationSettings.slider_force_weight'),
    (lambda: AllocationSettings(rate_weight=-1.0), 'AllocationSettings.rate_weight'),
    (lambda: AllocationSettings(rate_weight=(1.0, 2.0)), 'AllocationSettings.rate_weight'),
    (lambda: AllocationSettings(max_step='x'), 'AllocationSettings.max_step'),
    (lambda: AllocationSettings(max_step=0.0), 'AllocationSettings.max_step'),
    (lambda: AllocationSettings(tension_reference=[NAN]), 'AllocationSettings.tension_reference'),
    (lambda: AllocationSettings(feasibility_tolerance=INF), 'AllocationSettings.feasibility_tolerance'),
    (lambda: AllocationSettings(tension_weight=True), 'AllocationSettings.tension_weight'),
    (lambda: TensionAllocator('cplex'), 'solver'),
    (lambda: TensionAllocator(3), 'solver'),
    (lambda: TensionAllocator('qpsolvers:'), 'solver'),
    (lambda: TensionAllocator('daqp', settings={'rate_weight': 1.0}), 'settings'),
    (lambda: ROBOT.with_slider_status(['active', 'flying', 'active', 'active']), 'slider_status[slider2]'),
    (lambda: ROBOT.with_slider_status(['active']), 'slider_status'),
    (lambda: ROBOT.with_slider_status({'slider9': 'active'}), 'slider_status'),
    (lambda: ROBOT.with_slider_status('locked'), 'slider_status'),
    (lambda: load_robot('no_such_robot'), 'robot'),
    (lambda: load_robot('missing/dir/robot.yaml'), 'robot'),
])
def test_bad_settings_raise_config_error_naming_the_field(call, field):
    with pytest.raises(ConfigError) as info:
        call()
    assert str(info.value).startswith(field), str(info.value)


# ---------------------------------------------------------------------------------------------------
# allocation: invalid problems, the safe path, the hot path and a misbehaving solver
# ---------------------------------------------------------------------------------------------------

JAC = wrench.wrench_jacobian(ROBOT, POSE)
M = JAC.matrix.shape[1]


def fields(**changes):
    d = dict(matrix=JAC.matrix, wrench=np.array([1.0, -2.0, 0.1]), lower=JAC.lower, upper=JAC.upper, n_cables=4,
             equality_matrix=JAC.equality_matrix, equality_rhs=np.zeros(4))
    d.update(changes)
    return d


BAD_FIELDS = [
    ('matrix', np.full((3, M), NAN)), ('matrix', np.full((3, M), INF)), ('matrix', np.ones(3)),
    ('wrench', np.array([NAN, 0.0, 0.0])), ('wrench', np.array([0.0, -INF, 0.0])), ('wrench', np.zeros(2)),
    ('wrench', 'abc'), ('lower', np.full(M, NAN)), ('lower', np.full(M, -INF)), ('upper', np.full(M, INF)),
    ('lower', np.zeros(M - 1)), ('lower', JAC.upper + 1.0), ('n_cables', M + 1), ('n_cables', -1),
    ('n_cables', True), ('n_cables', 2.5), ('equality_matrix', np.full((4, M), NAN)),
    ('equality_matrix', np.zeros((4, M - 1))), ('equality_rhs', np.full(4, NAN)), ('equality_rhs', np.zeros(3)),
    ('x_prev', np.full(M, NAN)), ('x_prev', np.zeros(M - 1)),
]


@pytest.mark.parametrize('name, value', BAD_FIELDS, ids=[f'{n}-{i}' for i, (n, _) in enumerate(BAD_FIELDS)])
def test_allocation_problem_names_the_bad_field(name, value):
    with pytest.raises(InputError) as info:
        AllocationProblem(**fields(**{name: value}))
    message = str(info.value)
    assert f'AllocationProblem.{name}' in message or \
        (name in ('lower', 'upper') and 'AllocationProblem.lower/upper' in message), message


@pytest.mark.parametrize('name, value', BAD_FIELDS, ids=[f'{n}-{i}' for i, (n, _) in enumerate(BAD_FIELDS)])
def test_solve_safe_holds_the_last_command_on_invalid_input(name, value):
    allocator = TensionAllocator()
    good = allocator.solve_safe(**fields())
    assert good.status == STATUS_OPTIMAL
    bad = allocator.solve_safe(**fields(**{name: value}))
    assert bad.status == STATUS_INVALID and 'AllocationProblem' in bad.message, bad.message
    np.testing.assert_array_equal(bad.x, good.x)   # last safe command held
    np.testing.assert_array_equal(allocator.x_prev, good.x)
    after = allocator.solve_safe(**fields())   # and the next good problem is solved normally
    assert after.status == STATUS_OPTIMAL
    assert np.all(np.isfinite(after.x))


def test_solve_safe_without_a_previous_command_returns_an_empty_hold():
    result = TensionAllocator().solve_safe(**fields(wrench=np.array([NAN, 0.0, 0.0])))
    assert result.status == STATUS_INVALID and result.x.shape == (0,)
    assert TensionAllocator().solve_safe(**fields(), bogus=1).status == STATUS_INVALID


@pytest.mark.parametrize('name, value', [
    ('matrix', np.full((3, M), NAN)), ('wrench', np.array([NAN, 0.0, 0.0])), ('wrench', np.array([INF, 0.0, 0.0])),
    ('lower', np.full(M, NAN)), ('upper', np.full(M, NAN)), ('equality_rhs', np.full(4, NAN)),
    ('equality_matrix', np.full((4, M), NAN)), ('wrench', np.zeros(2)),
])
def test_solve_fast_raises_input_error_on_bad_arrays_and_keeps_its_state(name, value):
    allocator = TensionAllocator()
    x0, status = allocator.solve_fast(**fields())
    assert status == STATUS_OPTIMAL
    with np.errstate(all='ignore'):
        with pytest.raises(InputError):
            allocator.solve_fast(**fields(**{name: value}))
    x1, status = allocator.solve_fast(**fields())
    assert status == STATUS_OPTIMAL and np.all(np.isfinite(x1))
    np.testing.assert_allclose(x1, x0, atol=1e-9)


@pytest.mark.parametrize('magnitude', [1e3, 1e6, 1e12, 1e100, 1e300])
@pytest.mark.parametrize('path', ['solve_safe', 'solve_fast'])
def test_absurd_wrench_gives_a_finite_in_bounds_least_violation_answer(magnitude, path):
    allocator = TensionAllocator()
    w = magnitude * np.array([1.0, -0.5, 0.2])
    with np.errstate(all='ignore'):
        if path == 'solve_safe':
            result = allocator.solve_safe(**fields(wrench=w))
            x, status = result.x, result.status
        else:
            x, status = allocator.solve_fast(**fields(wrench=w))
    assert status == STATUS_INFEASIBLE
    assert np.all(np.isfinite(x)) and np.all(x >= JAC.lower) and np.all(x <= JAC.upper)


@pytest.mark.parametrize('robot_name', ['lab_4prpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'paper_4rpr'])
def test_singular_poses_are_answered_not_crashed_on(robot_name):
    """Platform against an edge (cables nearly collinear, no wrench closure): finite, in bounds, flagged."""
    robot = load_robot(robot_name)
    half = np.array(robot.frame_size) / 2 - np.array([robot.platform.width, robot.platform.height]) / 2
    allocator = TensionAllocator()
    for pose in ([half[0] * 0.999, 0.0, 0.0], [0.0, half[1] * 0.999, 0.0], [0.0, 0.0, 1.5],
                 [half[0] * 0.999, half[1] * 0.999, -1.4]):
        margin = float(aws.robot_capacity_margin(robot, pose))
        assert not math.isnan(margin)
        closure = bool(aws.robot_wrench_closure(robot, pose))
        result = allocator.solve_safe(allocation_problem(robot, pose, None, [0.0, 0.0, 0.0]))
        assert result.status in (STATUS_OPTIMAL, STATUS_INFEASIBLE)
        assert np.all(np.isfinite(result.x))
        assert np.all(result.x >= result_bounds(robot)[0]) and np.all(result.x <= result_bounds(robot)[1])
        if not closure and margin < 0:
            summary = aws.aws_summary(robot, pose)
            assert not summary.wrench_closure and summary.capacity_margin < 0


def result_bounds(robot):
    act = list(robot.active_sliders)
    return (np.r_[robot.tension_min, robot.slider_force_min[act]],
            np.r_[robot.tension_max, robot.slider_force_max[act]])


class _Boom(Exception):
    pass


def _raise(*args, **kwargs):
    raise _Boom('solver exploded')


class _ExplodingModel:
    """Stand-in for daqp.Model that raises (sabotage='raise') or answers NaN (sabotage='nan')."""

    nan = False

    def __init__(self):
        self.settings = {}

    def setup(self, *args):
        if not self.nan:
            raise _Boom('setup exploded')
        return 1

    def update(self, **kwargs):
        pass

    def solve(self):
        if not self.nan:
            raise _Boom('solve exploded')
        return np.full(M, np.nan), float('nan'), 1, {'iterations': 1}


def _sabotage_solvers(monkeypatch, how: str, allocator: TensionAllocator) -> None:
    """Make every QP / least-squares library the allocator uses raise, or answer NaN with a success flag
    (the allocator's persistent DAQP models are dropped so that the next solve builds a sabotaged one)."""
    for ws in allocator._workspaces.values():
        ws.daqp_model = None
        ws.osqp = None
    import daqp
    import osqp
    import quadprog
    import scipy.optimize

    if how == 'raise':
        monkeypatch.setattr(daqp, 'solve', _raise)
        monkeypatch.setattr(quadprog, 'solve_qp', _raise)
        monkeypatch.setattr(osqp, 'OSQP', _raise)
        monkeypatch.setattr(scipy.optimize, 'lsq_linear', _raise)
        monkeypatch.setattr(daqp, 'Model', _ExplodingModel)
        return

    def daqp_nan(H, f, *args, **kwargs):
        return np.full(len(f), np.nan), float('nan'), 1, {'iterations': 1}

    def quadprog_nan(G, a, *args, **kwargs):
        return np.full(len(a), np.nan), float('nan'), None, np.array([1, 0]), None, None

    class LsqNan:
        def __init__(self, n):
            self.x = np.full(n, np.nan)

    class NanModel(_ExplodingModel):
        nan = True

    class NanOsqp:
        def setup(self, P, q, *args, **kwargs):
            self.n = len(q)

        def update(self, **kwargs):
            pass

        def solve(self, **kwargs):
            info = type('Info', (), {'status_val': 1, 'iter': 1})()
            return type('Result', (), {'x': np.full(self.n, np.nan), 'info': info})()

    monkeypatch.setattr(daqp, 'solve', daqp_nan)
    monkeypatch.setattr(quadprog, 'solve_qp', quadprog_nan)
    monkeypatch.setattr(scipy.optimize, 'lsq_linear', lambda A, b, **kw: LsqNan(A.shape[1]))
    monkeypatch.setattr(daqp, 'Model', NanModel)
    monkeypatch.setattr(osqp, 'OSQP', NanOsqp)


@pytest.mark.parametrize('sabotage', ['raise', 'nan'])
@pytest.mark.parametrize('solver', ['daqp', 'quadprog', 'osqp'])
def test_a_failing_solver_never_escapes_and_the_answer_stays_in_bounds(monkeypatch, sabotage, solver):
    """Every solver library raising (or answering NaN with a success flag): solve_safe and solve_fast
    still return a finite answer inside the bounds, held from the last good one."""
    allocator = TensionAllocator(solver)
    good = allocator.solve_safe(**fields())
    assert good.status == STATUS_OPTIMAL
    _sabotage_solvers(monkeypatch, sabotage, allocator)
    for w in (np.array([1.0, -2.0, 0.1]), np.array([1e4, 0.0, 0.0])):
        with np.errstate(all='ignore'):
            result = allocator.solve_safe(**fields(wrench=w))
            x, status = allocator.solve_fast(**fields(wrench=w))
        assert result.solver == 'hold', (result.solver, result.message)   # nothing usable: last command held
        for answer, st in ((result.x, result.status), (x, status)):
            assert st == STATUS_INFEASIBLE
            np.testing.assert_array_equal(answer, good.x)
            assert np.all(answer >= JAC.lower) and np.all(answer <= JAC.upper)


def test_every_least_squares_method_failing_holds_the_previous_command(monkeypatch):
    allocator = TensionAllocator()
    good = allocator.solve_safe(**fields())
    _sabotage_solvers(monkeypatch, 'raise', allocator)
    result = allocator.solve_safe(**fields(wrench=np.array([5.0, 5.0, 0.0])))
    assert result.solver == 'hold' and result.status == STATUS_INFEASIBLE
    np.testing.assert_allclose(result.x, good.x)
    assert 'previous command held' in result.message


def test_a_nan_from_the_hot_path_is_caught(monkeypatch):
    """The persistent DAQP model answering NaN: the general path takes over, the answer is finite."""
    import daqp

    class NanModel:
        settings = {}

        def setup(self, *args):
            return 1

        def update(self, **kwargs):
            pass

        def solve(self):
            return np.full(M, np.nan), 0.0, 1, {'iterations': 1}

    monkeypatch.setattr(daqp, 'Model', NanModel)
    allocator = TensionAllocator()
    x, status = allocator.solve_fast(**fields())
    assert status == STATUS_OPTIMAL and np.all(np.isfinite(x))
    result = allocator.solve_safe(**fields())
    assert result.status == STATUS_OPTIMAL and np.all(np.isfinite(result.x))


# ---------------------------------------------------------------------------------------------------
# the simulator keeps the actuators within their limits whatever it is told
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('command', [
    [1e300] * 4 + [1e300] * 4, [-1e300] * 4 + [-1e300] * 4, [1e6, -1e6, 1e6, -1e6, 1e6, -1e6, 1e6, -1e6],
    [0.0] * 8,
])
def test_out_of_range_commands_are_clamped_by_the_rig(command):
    rig = sim.RigSimulator(ROBOT)
    rig.set_command(command)
    with np.errstate(all='ignore'):
        rig.advance(0.3)
    state = rig.state
    assert np.all(np.isfinite(state.pose)) and np.all(np.isfinite(state.tensions))
    assert np.all(state.tensions >= 0.0) and np.all(state.tensions <= ROBOT.tension_max + 1e-9)
    assert np.all(state.sliders >= ROBOT.slider_travel_min - 1e-9)
    assert np.all(state.sliders <= ROBOT.slider_travel_max + 1e-9)
    efforts = rig.measure().slider_forces
    assert np.all(np.isfinite(efforts))


def test_rejected_command_keeps_the_previous_one_in_force():
    rig = sim.RigSimulator(ROBOT)
    rig.set_command([10.0] * 4 + [0.0] * 4)
    for bad in ([NAN] * 8, [1.0] * 3, [INF] * 8):
        with pytest.raises(RcdprError):
            rig.set_command(bad)
    np.testing.assert_array_equal(rig.command.tensions, 10.0)
    assert rig.commands_received == 1


# ---------------------------------------------------------------------------------------------------
# regressions: bugs these tests found, fixed since (the docstring says what used to happen)
# ---------------------------------------------------------------------------------------------------

RAW = yaml.safe_load(resolve_robot_path('lab_4prpr').read_text())


def mutated(path, value):
    raw = copy.deepcopy(RAW)
    node = raw
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return raw


@pytest.mark.parametrize('path', [('frame', 'width'), ('platform', 'mass'), ('chains', 0, 'joints', 2, 'tension')])
def test_huge_integer_in_a_robot_file_is_a_config_error(path):
    """Was: robot._number: float(10**400) raised OverflowError (YAML reads 400 digits as an int)."""
    value = [0, 10 ** 400] if path[-1] == 'tension' else 10 ** 400
    with pytest.raises(ConfigError, match=path[-1]):
        robot_from_dict(mutated(path, value))


def test_huge_platform_size_is_a_config_error_not_an_overflow():
    """Was: robot_from_dict: default inertia mass * (width ** 2 + height ** 2) / 12 overflows with width 1e200
    (float ** raises OverflowError; width * width would give inf, rejected by _number)."""
    raw = mutated(('platform', 'width'), 1e200)
    del raw['platform']['inertia']
    with pytest.raises(ConfigError, match='platform'):
        robot_from_dict(raw)


@pytest.mark.parametrize('name', ['cable,1', 'cable:1'])
def test_joint_names_that_cannot_be_published_are_rejected_at_load(name):
    """Was: a cable named 'cable,1' loaded, but conversions.actuator_command_to_msg / matrix_to_msg refuse
    names with ',' or ':' (labels): the allocator would fail on every publish. Reject at load."""
    with pytest.raises(ConfigError, match=r'joints\[2\]\.name'):
        robot_from_dict(mutated(('chains', 0, 'joints', 2, 'name'), name))


@pytest.mark.parametrize('value', [None, 3])
def test_with_slider_status_of_a_non_sequence_is_a_config_error(value):
    """Was: Robot.with_slider_status(None) / (3): TypeError 'object is not iterable'."""
    with pytest.raises(ConfigError, match='slider_status'):
        ROBOT.with_slider_status(value)


@pytest.mark.parametrize('value', [None, 3])
def test_load_robot_of_a_non_path_is_a_config_error(value):
    """Was: load_robot(None): TypeError from pathlib."""
    with pytest.raises(ConfigError, match='robot'):
        load_robot(value)


def test_forward_kinematics_from_the_centre_does_not_report_a_wrong_pose_as_converged():
    """Was: exact (noise-free) lengths of paper_4prpr at pose (-0.075, 0, -0.3) with these sliders: FK from the
    frame centre stopped in a local minimum 26 mm / 16 mrad away with length residual 7.8e-5 m, below the
    default residual_limit 1e-6 + 1e-3 * max(lengths) = 5.7e-4 m, and returned converged=True."""
    robot = load_robot('paper_4prpr')
    pose = np.array([-0.075, 0.0, -0.3])
    s = robot.slider_travel_min + np.array([0.9375, 0.40625, 0.0625, 0.375]) * \
        (robot.slider_travel_max - robot.slider_travel_min)
    lengths = kinematics.cable_lengths(robot, pose, s)
    try:
        result = kinematics.forward_kinematics(robot, lengths, s)
    except KinematicsError:
        return   # refusing is fine
    np.testing.assert_allclose(result.pose, pose, atol=1e-6)


@pytest.mark.parametrize('kwargs', [{'max_iterations': 'x'}, {'tolerance': NAN}, {'residual_limit': NAN},
                                    {'max_iterations': -1}])
def test_forward_kinematics_validates_its_settings(kwargs):
    """Was: forward_kinematics(max_iterations='x') raised TypeError; NaN tolerance / residual_limit and a
    negative max_iterations were accepted silently."""
    lengths = kinematics.cable_lengths(ROBOT, [0.1, 0.0, 0.0])
    with pytest.raises(InputError, match=list(kwargs)[0]):
        kinematics.forward_kinematics(ROBOT, lengths, **kwargs)


def test_aws_generators_rejects_nan_slider_accelerations():
    """Was: aws_generators(slider_accel=[nan]*4) returned NaN tension bounds silently (effective_tension_bounds
    does not validate slider_accel); robot_capacity_margin then blames 'lower/upper'."""
    with pytest.raises(InputError, match='slider_accel'):
        aws.aws_generators(ROBOT, np.zeros(3), None, slider_accel=[NAN] * 4)


def test_robot_capacity_margin_names_a_short_slider_accel():
    """Was: robot_capacity_margin(slider_accel=[0, 0, 0]) on a 4-slider robot: numpy broadcast ValueError."""
    with pytest.raises(InputError, match='slider_accel'):
        aws.robot_capacity_margin(ROBOT, np.zeros(3), None, slider_accel=[0.0] * 3)


@pytest.mark.parametrize('call', [
    lambda: wrench.paper_wrench_matrix(ROBOT, 'abc'),
    lambda: aws.robot_capacity_margin(ROBOT, np.zeros(3), required='abc'),
])
def test_non_numeric_arguments_are_input_errors(call):
    """Was: paper_wrench_matrix(pose='abc') and as_required('abc'): ValueError from np.asarray."""
    with pytest.raises(InputError):
        call()
