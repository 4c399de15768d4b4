"""Property-based tests of the numerical core on random robots and poses (hypothesis, derandomized).

Properties
----------
* Allocation on a feasible request (``b = A x`` for ``x`` inside the bounds): status ``optimal``, the
  answer is finite and inside its bounds exactly, the constraint residual is below ``1e-7`` (relative to
  ``max(1, |b|_inf)``); with a rate limit the answer stays inside the rate-limited window.
* AWS and allocation agree: capacity margin ``> eps`` => the allocation is optimal with a tiny
  residual; margin ``< -eps`` => ``infeasible_least_violation`` with a residual ``> 0``.
* Forward kinematics inverts inverse kinematics at non-singular poses (from a nearby initial pose, as
  in a control loop); from a cold start on a bundled robot it returns a pose with the measured cable
  lengths or raises KinematicsError, never another pose.
* Robot YAML fuzz: a mutation of a valid description (field deleted, wrong type, NaN/inf, min > max,
  coincident exit points, zero-length cable) is either still valid or raises ConfigError naming the
  field, never another exception type.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rcdpr_ros.core.allocation import (STATUS_INFEASIBLE, STATUS_OPTIMAL, AllocationProblem, AllocationSettings,
                                       TensionAllocator, allocation_problem)
from rcdpr_ros.core.aws import aws_generators, capacity_margin
from rcdpr_ros.core.errors import ConfigError, GeometryError, KinematicsError
from rcdpr_ros.core.kinematics import cable_geometry, cable_lengths, forward_kinematics, length_jacobian
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict
from rcdpr_ros.core.wrench import wrench_jacobian

import yaml

SETTINGS = dict(derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.filter_too_much])
STATUSES = ('active', 'passive', 'locked')
BUNDLED = ('lab_4prpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'paper_4rpr')
RESIDUAL_TOL = 1e-7


# ---------------------------------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------------------------------

unit = st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False)
sym = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def robot_dicts(draw, n_min: int = 4, n_max: int = 8):
    """A valid robot description (at least DOF + 1 = 4 chains): exit points on the frame edges (fixed or
    on a rail along the edge), attachments inside the platform, limits with min <= max (sometimes equal),
    random slider statuses."""
    width = draw(st.floats(0.5, 4.0))
    height = draw(st.floats(0.5, 4.0))
    pw = draw(st.floats(0.1, 0.4)) * width
    ph = draw(st.floats(0.1, 0.4)) * height
    n = draw(st.integers(n_min, n_max))
    half = (width / 2, height / 2)
    chains, exits, attachments = [], [], []
    for i in range(n):
        edge = draw(st.sampled_from(('top', 'bottom', 'left', 'right')))
        along = width if edge in ('top', 'bottom') else height
        if edge in ('top', 'bottom'):
            origin = [0.0, half[1] if edge == 'top' else -half[1]]
            direction = [draw(st.sampled_from((1.0, -1.0))), 0.0]
        else:
            origin = [half[0] if edge == 'right' else -half[0], 0.0]
            direction = [0.0, draw(st.sampled_from((1.0, -1.0)))]
        s_home = draw(sym) * 0.45 * along
        exit_point = [origin[0] + s_home * direction[0], origin[1] + s_home * direction[1]]
        attachment = [draw(sym) * pw / 2, draw(sym) * ph / 2]
        t_min = draw(st.floats(0.0, 10.0))
        fixed = draw(st.integers(0, 9)) == 0   # now and then a fixed tension (T_min = T_max)
        t_max = t_min + (0.0 if fixed else draw(st.floats(0.0, 100.0)))
        cable = {'name': f'cable{i}', 'type': 'P', 'status': 'active', 'tension': [t_min, t_max],
                 'length': [1e-3, 10.0 * (width + height)]}
        contact = {'name': f'contact{i}', 'type': 'R', 'status': 'passive', 'attachment': attachment}
        if draw(st.booleans()):
            f_min = draw(st.floats(-50.0, 50.0))
            f_max = f_min + draw(st.floats(0.0, 60.0))
            slider = {'name': f'slider{i}', 'type': 'P', 'status': draw(st.sampled_from(STATUSES)),
                      'force': [f_min, f_max], 'mass': draw(st.floats(0.01, 5.0)),
                      'damping': draw(st.floats(0.0, 10.0)),
                      'rail': {'origin': origin, 'direction': direction,
                               'travel': [-0.5 * along, 0.5 * along], 'home': s_home}}
            joints = [slider, {'name': f'pivot{i}', 'type': 'R', 'status': 'passive'}, cable, contact]
        else:
            joints = [{'name': f'pivot{i}', 'type': 'R', 'status': 'passive', 'anchor': exit_point}, cable,
                      contact]
        chains.append({'name': f'chain{i}', 'joints': joints})
        exits.append(exit_point)
        attachments.append(attachment)
    for pts in (exits, attachments):
        p = np.array(pts)
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1]) + np.eye(n)
        assume(d.min() > 1e-3)
    return {'name': 'random', 'frame': {'width': width, 'height': height},
            'platform': {'width': pw, 'height': ph, 'mass': draw(st.floats(0.1, 5.0))},
            'gravity': [0.0, 0.0], 'chains': chains}


@st.composite
def configurations(draw, robot_dict_strategy=None):
    """(robot, pose, sliders) with the platform well inside the frame and every cable longer than 1 mm."""
    raw = draw(robot_dict_strategy or robot_dicts())
    robot = robot_from_dict(raw)
    fw, fh = robot.frame_size
    x = draw(sym) * 0.4 * (fw - robot.platform.width) / 2
    y = draw(sym) * 0.4 * (fh - robot.platform.height) / 2
    phi = draw(sym) * 0.5
    s = np.array([lo + draw(st.floats(0.05, 0.95)) * (hi - lo)
                  for lo, hi in zip(robot.slider_travel_min, robot.slider_travel_max)])
    pose = np.array([x, y, phi])
    assume(np.min(cable_lengths(robot, pose, s)) > 1e-3)
    return robot, pose, s


def fractions(m: int):
    return st.lists(unit, min_size=m, max_size=m).map(np.array)


def residual_scale(b: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0


def check_in_bounds(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    assert np.all(np.isfinite(x)), x
    assert np.all(x >= lower) and np.all(x <= upper), (x, lower, upper)


# ---------------------------------------------------------------------------------------------------
# allocation
# ---------------------------------------------------------------------------------------------------

@settings(max_examples=120, **SETTINGS)
@given(config=configurations(), formulation=st.sampled_from(('statics', 'paper')),
       frame=st.sampled_from(('platform', 'world')), data=st.data())
def test_feasible_requests_are_met_exactly_within_bounds(config, formulation, frame, data):
    robot, pose, sliders = config
    jac = wrench_jacobian(robot, pose, sliders, formulation=formulation, frame=frame)
    m = jac.matrix.shape[1]
    x_true = jac.lower + data.draw(fractions(m)) * (jac.upper - jac.lower)
    problem = AllocationProblem(matrix=jac.matrix, wrench=jac.matrix @ x_true, lower=jac.lower,
                                upper=jac.upper, n_cables=robot.n_cables, equality_matrix=jac.equality_matrix,
                                equality_rhs=jac.equality_matrix @ x_true)
    allocator = TensionAllocator()
    for attempt in range(2):   # cold, then warm (persistent DAQP model)
        result = allocator.solve_safe(problem)
        check_in_bounds(result.x, jac.lower, jac.upper)
        assert result.status == STATUS_OPTIMAL, (attempt, result.status, result.message)
        scale = residual_scale(problem.constraint_rhs())
        assert result.residual.wrench <= RESIDUAL_TOL * scale, result.residual
        assert result.residual.equality <= RESIDUAL_TOL * scale, result.residual
        assert np.all(np.isfinite(result.achieved_wrench))


@settings(max_examples=80, **SETTINGS)
@given(config=configurations(), data=st.data(), max_step=st.floats(0.01, 20.0))
def test_rate_limited_answers_stay_in_the_actuator_bounds_and_the_rate_window(config, data, max_step):
    robot, pose, sliders = config
    jac = wrench_jacobian(robot, pose, sliders)
    m = jac.matrix.shape[1]
    allocator = TensionAllocator(settings=AllocationSettings(max_step=max_step, rate_weight=0.5))
    previous = None
    for _ in range(3):
        spread = data.draw(st.floats(0.0, 3.0))   # > 1: the request may lie outside the AWS
        x_req = 0.5 * (jac.lower + jac.upper) + spread * (data.draw(fractions(m)) - 0.5) * (jac.upper - jac.lower)
        result = allocator.solve_safe(matrix=jac.matrix, wrench=jac.matrix @ x_req, lower=jac.lower,
                                      upper=jac.upper, n_cables=robot.n_cables,
                                      equality_matrix=jac.equality_matrix)
        check_in_bounds(result.x, jac.lower, jac.upper)
        assert result.status in (STATUS_OPTIMAL, STATUS_INFEASIBLE)
        if previous is not None:
            lo = np.clip(previous - max_step, jac.lower, jac.upper)
            hi = np.clip(previous + max_step, jac.lower, jac.upper)
            assert np.all(result.x >= lo) and np.all(result.x <= hi), (result.x, lo, hi)
        previous = result.x


@settings(max_examples=120, **SETTINGS)
@given(config=configurations(), formulation=st.sampled_from(('statics', 'paper')), data=st.data())
def test_capacity_margin_agrees_with_allocation_feasibility(config, formulation, data):
    robot, pose, sliders = config
    mats, lo, hi, _ = aws_generators(robot, pose, sliders, formulation=formulation, frame='platform')
    m = mats.shape[-1]
    spread = data.draw(st.floats(0.0, 2.5))
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    # An AWS empty by a round-off amount (e.g. slider force limits [6e-195, 6e-195] N leaving no tension
    # but 0) is feasible to every solver tolerance: either verdict is right there.
    assume(not np.any((lo > hi) & (lo - hi <= 1e-9)))
    if np.any(lo > hi):   # empty AWS (slider limits leave no tension): request anything
        w = data.draw(st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3).map(np.array))
    else:
        w = mats @ (centre + spread * (2.0 * data.draw(fractions(m)) - 1.0) * half)
    margin = float(capacity_margin(mats, lo, hi, required=w))
    # An AWS of rank <= 1 has margin -inf by convention, even when it contains the request (e.g. every
    # tension fixed at 0 and w = 0): the margin says nothing there.
    generators = mats * np.where(hi > lo, hi - lo, 0.0)
    assume(np.any(lo > hi) or np.linalg.matrix_rank(generators, tol=1e-9 * max(1.0, np.abs(generators).max())) >= 2)
    finite_hi = np.where(np.isfinite(hi), hi, 0.0)
    scale = max(1.0, float(np.max(np.abs(w))), float(np.max(np.abs(mats @ finite_hi))))
    eps = 1e-6 * scale
    assume(not (-eps <= margin <= eps))
    problem = allocation_problem(robot, pose, sliders, w, frame='platform', formulation=formulation)
    result = TensionAllocator().solve_safe(problem)
    check_in_bounds(result.x, problem.lower, problem.upper)
    total = math.hypot(result.residual.wrench, result.residual.equality)
    if margin > eps:
        assert result.status == STATUS_OPTIMAL, (margin, result.status, result.message)
        assert total <= RESIDUAL_TOL * residual_scale(problem.constraint_rhs()), (margin, result.residual)
    else:
        assert result.status == STATUS_INFEASIBLE, (margin, result.status, result.residual)
        assert total > 0.0, (margin, result.residual)


# ---------------------------------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------------------------------

@settings(max_examples=150, **SETTINGS)
@given(config=configurations(), offset=st.lists(st.floats(-0.01, 0.01), min_size=3, max_size=3))
def test_forward_kinematics_inverts_inverse_kinematics(config, offset):
    robot, pose, sliders = config
    jac = length_jacobian(robot, pose, sliders)
    size = max(robot.frame_size)
    sv = np.linalg.svd(jac * np.array([1.0, 1.0, 1.0 / size]), compute_uv=False)   # scale phi to metres
    assume(sv[-1] > 1e-2 * sv[0])   # locally unique: FK is only defined away from singular poses
    lengths = cable_lengths(robot, pose, sliders)
    result = forward_kinematics(robot, lengths, sliders, initial_pose=pose + np.array(offset) * [size, size, 1.0])
    assert result.converged
    np.testing.assert_allclose(result.pose, pose, atol=1e-6)
    assert result.residual <= 1e-8


@settings(max_examples=150, **SETTINGS)
@given(name=st.sampled_from(BUNDLED), u=st.lists(sym, min_size=3, max_size=3),
       s=st.lists(st.floats(0.05, 0.95), min_size=4, max_size=4))
def test_forward_kinematics_cold_start_never_returns_a_wrong_pose(name, u, s):
    """No initial pose (start-up, or after a restart of a node): the true pose or KinematicsError."""
    robot = load_robot(name)
    fw, fh = robot.frame_size
    pose = np.array([u[0] * 0.3 * fw, u[1] * 0.3 * fh, u[2] * 0.6])
    sl = robot.slider_travel_min + np.array(s[:robot.n_sliders]) * (robot.slider_travel_max - robot.slider_travel_min)
    try:
        lengths = cable_lengths(robot, pose, sl)
    except GeometryError:
        assume(False)
    try:
        result = forward_kinematics(robot, lengths, sl)
    except KinematicsError as exc:
        assert exc.residual > 0 and np.isfinite(exc.residual)
        return
    # converged: the measured lengths, and (4 cables on 3 DOF, no measurement noise) the true pose
    np.testing.assert_allclose(cable_lengths(robot, result.pose, sl), lengths, atol=1e-6)
    np.testing.assert_allclose(result.pose, pose, atol=1e-6)


# ---------------------------------------------------------------------------------------------------
# robot description fuzz
# ---------------------------------------------------------------------------------------------------

def _paths(node, prefix=()):
    """Every path (tuple of keys / indices) into a nested dict/list, containers included."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out.extend(_paths(v, prefix + (i,)))
    return out


def _path_text(source: str, path: tuple) -> str:
    text = source
    for p in path:
        text += f'[{p}]' if isinstance(p, int) else f'.{p}'
    return text


def _get(d, path):
    for p in path:
        d = d[p]
    return d


def _set(d, path, value):
    _get(d, path[:-1])[path[-1]] = value


#: Fields that may be omitted (they have defaults) or whose value is free text.
OPTIONAL = {'mass', 'damping', 'inertia', 'linear_damping', 'angular_damping', 'gravity', 'length', 'description'}
OPTIONAL_STATUS_PARENTS = ('R', 'cable')   # status of revolutes and cables defaults

WRONG_VALUES = [None, 'text', [1.0], {'a': 1}, True, -3, [[1.0, 2.0]], float('nan'), float('inf'),
                -float('inf'), []]


def _base_dicts():
    out = [yaml.safe_load(resolve_robot_path(n).read_text()) for n in BUNDLED]
    return out


BASE = _base_dicts()


def _expected_field(path: tuple) -> str:
    """The part of the path the message must show: the container key for an element of a vector."""
    if path and isinstance(path[-1], int):
        parent = path[:-1]
        if parent and parent[-1] in ('chains', 'joints'):
            return _path_text('robot', path)
        return _path_text('robot', parent)
    return _path_text('robot', path)


def _load(raw):
    return robot_from_dict(raw, source='robot')


@settings(max_examples=200, **SETTINGS)
@given(base=st.sampled_from(range(len(BASE))), data=st.data(),
       kind=st.sampled_from(('delete', 'wrong_value')))
def test_mutated_descriptions_raise_config_error_naming_the_field(base, data, kind):
    raw = copy.deepcopy(BASE[base])
    paths = [p for p in _paths(raw) if not (kind == 'delete' and isinstance(p[-1], int))]
    path = data.draw(st.sampled_from(paths))
    if kind == 'delete':
        del _get(raw, path[:-1])[path[-1]]
    else:
        value = data.draw(st.sampled_from(WRONG_VALUES))
        old = _get(raw, path)
        assume(not (value == old and type(value) is type(old)))
        _set(raw, path, copy.deepcopy(value))
    try:
        robot = _load(raw)
    except ConfigError as exc:
        message = str(exc)
        key = path[-1] if not isinstance(path[-1], int) else None
        field = _expected_field(path)
        # Checks that follow the per-field ones (coincident / outside / duplicate) name the chains.
        chain = _path_text('robot', path[:2]) if path[0] == 'chains' and len(path) >= 2 else None
        assert field in message or (key is not None and f'.{key}' in message) or \
            (chain is not None and chain in message), (path, kind, message)
        return
    # Still valid: only a benign edit may load (an optional field deleted, a valid string or number
    # put in its place), and whatever loads is consistent.
    leaf = [p for p in path if not isinstance(p, int)][-1]
    if kind == 'delete':
        assert leaf in OPTIONAL or leaf == 'status', (path, kind)
    else:
        assert leaf == 'description' or isinstance(value, str) or \
            (isinstance(value, int) and not isinstance(value, bool)), (path, kind, value)
    _assert_consistent(robot)


def _assert_consistent(robot) -> None:
    for attr in ('attachments', 'rail_origins', 'rail_directions', 'tension_min', 'tension_max', 'length_min',
                 'length_max', 'slider_force_min', 'slider_force_max', 'slider_travel_min', 'slider_travel_max',
                 'slider_home', 'slider_mass', 'gravity'):
        assert np.all(np.isfinite(getattr(robot, attr))), attr
    assert np.all(robot.tension_min >= 0) and np.all(robot.tension_min <= robot.tension_max)
    assert np.all(robot.length_min <= robot.length_max)
    assert np.all(robot.slider_force_min <= robot.slider_force_max)
    assert np.all(robot.slider_travel_min <= robot.slider_home) and np.all(robot.slider_home <= robot.slider_travel_max)
    assert all(isinstance(n, str) and n for n in robot.joint_names + robot.actuator_names)
    p = robot.platform
    assert min(p.width, p.height, p.mass, p.inertia) > 0 and min(p.linear_damping, p.angular_damping) >= 0


@settings(max_examples=60, **SETTINGS)
@given(base=st.sampled_from(range(len(BASE))), data=st.data())
def test_min_above_max_is_rejected_naming_the_interval(base, data):
    raw = copy.deepcopy(BASE[base])
    intervals = [p for p in _paths(raw) if p[-1] in ('tension', 'length', 'force', 'travel')]
    path = data.draw(st.sampled_from(intervals))
    lo, hi = _get(raw, path)
    gap = data.draw(st.floats(1e-6, 10.0))
    _set(raw, path, [float(hi) + gap, float(lo)])
    with pytest.raises(ConfigError) as info:
        _load(raw)
    assert _path_text('robot', path) in str(info.value) and '>' in str(info.value)


@settings(max_examples=60, **SETTINGS)
@given(raw=robot_dicts(), data=st.data())
def test_coincident_exit_points_and_zero_length_cables_are_rejected(raw, data):
    robot_from_dict(raw)   # the generated description is valid
    raw = copy.deepcopy(raw)
    n = len(raw['chains'])
    a, b = data.draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=2, unique=True))

    def exit_point(chain):
        j = chain['joints'][0]
        if 'rail' in j:
            r = j['rail']
            return [r['origin'][0] + r['home'] * r['direction'][0], r['origin'][1] + r['home'] * r['direction'][1]]
        return list(j['anchor'])

    def move_exit(chain, point):
        j = chain['joints'][0]
        if 'rail' in j:
            r = j['rail']
            r['origin'] = [point[0] - r['home'] * r['direction'][0], point[1] - r['home'] * r['direction'][1]]
        else:
            j['anchor'] = list(point)

    what = data.draw(st.sampled_from(('coincident_exit', 'coincident_attachment', 'zero_length',
                                      'zero_length_range')))
    if what == 'coincident_exit':
        move_exit(raw['chains'][b], exit_point(raw['chains'][a]))
        expect = 'coincident exit point'
    elif what == 'coincident_attachment':
        raw['chains'][b]['joints'][-1]['attachment'] = list(raw['chains'][a]['joints'][-1]['attachment'])
        expect = 'coincident attachment'
    elif what == 'zero_length':
        move_exit(raw['chains'][a], raw['chains'][a]['joints'][-1]['attachment'])
        expect = 'zero-length cable'
    else:
        raw['chains'][a]['joints'][-2]['length'] = [0.0, 0.0]
        expect = 'zero-length cable range'
    with pytest.raises(ConfigError) as info:
        robot_from_dict(raw, source='robot')
    message = str(info.value)
    assert expect in message, message
    assert f'chains[{a}]' in message or f'chains[{b}]' in message, message


@settings(max_examples=60, **SETTINGS)
@given(raw=robot_dicts())
def test_generated_descriptions_are_valid_robots(raw):
    robot = robot_from_dict(raw)
    assert 3 <= robot.n_cables <= 8
    assert np.all(robot.tension_min <= robot.tension_max)
    assert np.all(robot.slider_force_min <= robot.slider_force_max)
    geometry = cable_geometry(robot, np.zeros(3))
    assert np.all(np.isfinite(geometry.directions))
