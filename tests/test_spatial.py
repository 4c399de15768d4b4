"""Spatial (6-DOF) robots: model, SE(3) kinematics, 6D statics and wrench sets, allocation.

Independent checks: finite differences of the cable lengths (twist Jacobians, virtual work), the
generalised cross product against an SVD null space, the 6D margin against the facets of scipy's
convex hull of the zonotope's vertices, and the feasibility verdict against a scipy LP.
"""
from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest
import yaml
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from rcdpr_ros.core import se3
from rcdpr_ros.core import spatial_statics as ss
from rcdpr_ros.core.allocation import AllocationProblem, TensionAllocator
from rcdpr_ros.core.errors import ConfigError, GeometryError, InputError
from rcdpr_ros.core.robot import load_robot, resolve_robot_path
from rcdpr_ros.core.spatial import SpatialRobot, is_spatial, spatial_robot_from_dict, spatial_robot_to_dict

from problems import random_spatial_poses

HOME = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope='module')
def ipanema():
    return load_robot('ipanema_8')


@pytest.fixture(scope='module')
def rails():
    return load_robot('spatial_8prpr')


@pytest.fixture(scope='module')
def raw_rails():
    return yaml.safe_load(resolve_robot_path('spatial_8prpr').read_text())


def pulley_robot(ipanema):
    raw = spatial_robot_to_dict(ipanema)
    axes = [[0, 0, 1], [0.3, 0.1, 1.0], [0, 0, -1], [1, 0, 0.2], [0, 0, 1], [0, 0.2, 1], [0, 0, 1], [0.1, 0, -1]]
    for ch, ax in zip(raw['chains'], axes):
        ch['joints'][0]['pulley'] = {'radius': 0.1, 'axis': ax}
    return spatial_robot_from_dict(raw, 'pulleys')


# ---------------------------------------------------------------------------------------------------
# model
# ---------------------------------------------------------------------------------------------------

def test_bundled_spatial_robots_load(ipanema, rails):
    assert isinstance(ipanema, SpatialRobot) and is_spatial(ipanema)
    assert not is_spatial(load_robot('paper_4prpr'))
    assert ipanema.n_cables == 8 and ipanema.n_sliders == 0
    assert rails.n_sliders == 8 and rails.active_sliders == tuple(range(8))
    np.testing.assert_allclose(ipanema.frame_size, (4.0, 3.0, 2.0))
    assert sorted(map(tuple, np.abs(ipanema.attachments.T).round(3))) == [(0.06, 0.06, 0.0)] * 8
    # The rails at home put the exit points on the IPAnema corners.
    np.testing.assert_allclose(se3.pivot_points(rails), se3.pivot_points(ipanema))
    assert rails.actuator_names[-1] == 'slider8' and len(rails.actuator_names) == 16


def test_round_trip_dict(rails):
    again = spatial_robot_from_dict(spatial_robot_to_dict(rails), 'again')
    np.testing.assert_array_equal(again.rail_directions, rails.rail_directions)
    np.testing.assert_array_equal(again.platform.inertia, rails.platform.inertia)
    assert again.slider_status == rails.slider_status


@pytest.mark.parametrize('path, value, message', [
    (('dof',), 3, 'dof'),
    (('frame', 'size'), [4.0, 0.0, 2.0], 'frame.size'),
    (('platform', 'inertia'), [[1, 2, 0], [0, 1, 0], [0, 0, 1]], 'not symmetric'),
    (('platform', 'inertia'), [1.0, -1.0, 1.0], 'positive definite'),
    (('platform', 'mass'), 0.0, 'platform.mass'),
    (('gravity',), [0.0, -9.81], 'gravity'),
    (('chains', 0, 'joints', 0, 'rail', 'direction'), [0.0, 0.0, 0.0], 'zero vector'),
    (('chains', 0, 'joints', 0, 'rail', 'home'), 0.5, 'outside travel'),
    (('chains', 0, 'joints', 1, 'pulley'), {'radius': 0.1, 'axis': [0, 0, 0]}, 'pulley.axis'),
    (('chains', 0, 'joints', 2, 'tension'), [10.0, 1.0], 'min 10.0 > max 1.0'),
    (('chains', 0, 'joints', 3, 'attachment'), [0.5, 0.0, 0.0], 'outside the'),
    (('chains', 0, 'joints', 0, 'rail', 'origin'), [-9.0, 1.5, 0.0], 'outside the frame'),
    (('chains', 1, 'joints', 0, 'name'), 'slider1', 'duplicate names'),
])
def test_invalid_spatial_descriptions_name_the_field(raw_rails, path, value, message):
    raw = copy.deepcopy(raw_rails)
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=message):
        spatial_robot_from_dict(raw, 'bad')


def test_unknown_spatial_field_is_refused(raw_rails):
    raw = copy.deepcopy(raw_rails)
    raw['chains'][2]['joints'][1]['pully'] = {'radius': 0.1}
    with pytest.raises(ConfigError, match=r"chains\[2\].joints\[1\]: unknown field\(s\) \['pully'\]"):
        spatial_robot_from_dict(raw, 'bad')


def test_zero_length_rail_is_a_fixed_exit_point(raw_rails):
    raw = copy.deepcopy(raw_rails)
    raw['chains'][0]['joints'][0]['rail']['travel'] = [2.0, 2.0]
    robot = spatial_robot_from_dict(raw, 'fixed')
    assert robot.chains[0].slider.rail.travel == (2.0, 2.0)
    np.testing.assert_allclose(se3.pivot_points(robot)[:, 0], [-2.0, 1.5, 2.0])


def test_with_slider_status_and_tension_limits(rails):
    locked = rails.with_slider_status(['locked'] * 8)
    assert locked.active_sliders == () and len(locked.actuator_names) == 8
    r2 = rails.with_tension_limits(1.0, 500.0)
    assert np.all(r2.tension_min == 1.0) and np.all(r2.tension_max == 500.0)
    with pytest.raises(ConfigError, match='slider_status'):
        rails.with_slider_status(['frozen'] * 8)


# ---------------------------------------------------------------------------------------------------
# SE(3) helpers and kinematics
# ---------------------------------------------------------------------------------------------------

def test_rotation_conversions_round_trip():
    rng = np.random.default_rng(1)
    rv = rng.normal(size=(50, 3))
    rv = rv / np.linalg.norm(rv, axis=1, keepdims=True) * rng.uniform(0, np.pi - 1e-3, (50, 1))
    rot = se3.rotvec_to_matrix(rv)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)
    np.testing.assert_allclose(se3.matrix_to_rotvec(rot), rv, atol=1e-9)
    q = se3.matrix_to_quaternion(rot)
    np.testing.assert_allclose(se3.quaternion_to_matrix(q), rot, atol=1e-12)
    # rotation about z by 90 deg
    np.testing.assert_allclose(se3.rotvec_to_matrix([0, 0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    p, r = se3.as_pose([1, 2, 3, 0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    with pytest.raises(InputError, match='pose'):
        se3.as_pose([1, 2, 3])
    with pytest.raises(InputError, match='zero quaternion'):
        se3.as_pose([0, 0, 0, 0, 0, 0, 0])


def test_adjoint_maps_twists_between_points():
    rng = np.random.default_rng(2)
    rot = se3.rotvec_to_matrix(rng.normal(size=3))
    t = rng.normal(size=3)
    ad = se3.adjoint(rot, t)
    # A pure rotation about the local z axis through the frame origin t: v = t x w at the reference point 0.
    twist = ad @ np.array([0, 0, 0, 0, 0, 1.0])
    w = rot[:, 2]
    np.testing.assert_allclose(twist[3:], w)
    np.testing.assert_allclose(twist[:3], np.cross(t, w))
    # Ad(T1 T2) = Ad(T1) Ad(T2)
    rot2, t2 = se3.rotvec_to_matrix(rng.normal(size=3)), rng.normal(size=3)
    np.testing.assert_allclose(se3.adjoint(rot @ rot2, rot @ t2 + t), ad @ se3.adjoint(rot2, t2), atol=1e-12)


def test_ipanema_home_lengths_match_hand_computation(ipanema):
    g = se3.spatial_geometry(ipanema, HOME)
    expected = np.linalg.norm([2 - 0.06, 1.5 - 0.06, 1.0])
    np.testing.assert_allclose(g.lengths, expected, rtol=1e-12)
    np.testing.assert_allclose(g.exit_points, g.pivots)


def _fd_length_jacobian(robot, pose, sliders=None, h=1e-6):
    p0, r0 = se3.as_pose(pose)
    cols = []
    for k in range(6):
        tw = np.zeros(6)
        tw[k] = h
        pp, rp = se3.compose_twist(p0, r0, tw)
        pm, rm = se3.compose_twist(p0, r0, -tw)
        lp = se3.cable_lengths(robot, se3.pose_vector(pp, rp), sliders)
        lm = se3.cable_lengths(robot, se3.pose_vector(pm, rm), sliders)
        cols.append((lp - lm) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize('with_pulleys', [False, True])
def test_length_jacobian_is_minus_wrench_transpose_by_finite_differences(ipanema, with_pulleys):
    robot = pulley_robot(ipanema) if with_pulleys else ipanema
    rng = np.random.default_rng(3)
    for pose in random_spatial_poses(rng, 6):
        jac = se3.length_jacobian(robot, pose)
        np.testing.assert_allclose(jac, _fd_length_jacobian(robot, pose), atol=2e-7)
        w = ss.wrench_matrix6(robot, pose)
        np.testing.assert_allclose(jac, -w.T, atol=1e-12)  # virtual work


def test_pulley_geometry_wraps_and_is_tangent(ipanema):
    robot = pulley_robot(ipanema)
    rng = np.random.default_rng(4)
    pose = random_spatial_poses(rng, 1)[0]
    g = se3.spatial_geometry(robot, pose)
    assert np.all(g.wrap > 0) and np.all(g.wrap < 2 * np.pi)
    # Total length = arc + free length; the free segment leaves the pulley tangentially:
    # the tangent point is at distance r from the pulley centre, perpendicular to the free segment.
    np.testing.assert_allclose(g.lengths, 0.1 * g.wrap + g.free_lengths)
    np.testing.assert_allclose(np.linalg.norm(g.exit_points - g.attachment_points, axis=0), g.free_lengths)
    z = robot.pulley_axis
    rel = g.attachment_points - g.pivots
    xp = rel - np.sum(rel * z, 0) * z
    xp /= np.linalg.norm(xp, axis=0)
    centre = g.pivots + 0.1 * xp
    np.testing.assert_allclose(np.linalg.norm(g.exit_points - centre, axis=0), 0.1, atol=1e-12)
    np.testing.assert_allclose(np.sum((g.exit_points - centre) * g.directions, 0), 0.0, atol=1e-12)
    # A pulley lengthens the cable compared with the bare exit point only by less than pi r.
    bare = se3.cable_lengths(ipanema, pose)
    assert np.all(np.abs(g.lengths - bare) < np.pi * 0.1)


def test_pulley_wrap_by_hand(ipanema):
    """Two hand-solved cases of a pulley of radius r = 0.05 m with a vertical swivel axis at A."""
    raw = spatial_robot_to_dict(ipanema)
    r = 0.05
    raw['chains'][0]['joints'][0]['pulley'] = {'radius': r, 'axis': [0, 0, 1]}
    robot = spatial_robot_from_dict(raw, 'p')
    a, b = robot.rail_origins[:, 0], robot.attachments[:, 0]
    # Attachment 1 m straight below A (pulley facing +x): the cable leaves at once, wrap 0, length 1 m.
    g = se3.spatial_geometry(robot, np.concatenate([a - b + [1e-12, 0.0, -1.0], np.zeros(3)]))
    assert g.wrap[0] == pytest.approx(0.0, abs=1e-9) and g.lengths[0] == pytest.approx(1.0, abs=1e-9)
    # Attachment level with A, L = 1 m along +x: the cable, arriving down the axis, wraps a quarter turn
    # and a bit more under the pulley, beta = pi - atan(l_f / r) with l_f = sqrt((L - r)^2 - r^2).
    g = se3.spatial_geometry(robot, np.concatenate([a - b + [1.0, 0.0, 0.0], np.zeros(3)]))
    lf = np.sqrt((1.0 - r) ** 2 - r ** 2)
    assert g.wrap[0] == pytest.approx(np.pi - np.arctan(lf / r), abs=1e-12)
    assert g.lengths[0] == pytest.approx(r * (np.pi - np.arctan(lf / r)) + lf, abs=1e-12)
    np.testing.assert_allclose(g.swivel[0], 0.0, atol=1e-12)


def test_slider_length_jacobian_by_finite_differences(rails):
    rng = np.random.default_rng(5)
    s0 = rails.home_sliders() + rng.uniform(-0.3, 0.0, 8) * np.where(rails.slider_home > 1.5, 1, -1)
    pose = random_spatial_poses(rng, 1)[0]
    jac = se3.slider_length_jacobian(rails, pose, s0)
    h = 1e-6
    fd = np.column_stack([(se3.cable_lengths(rails, pose, s0 + h * e) - se3.cable_lengths(rails, pose, s0 - h * e))
                          / (2 * h) for e in np.eye(8)])
    np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_chain_twist_jacobian_gives_length_rates(rails):
    """Joint twists built by adjoints: the cable joint rate that realises a platform twist (slider still)
    equals the finite-difference rate of the cable length; the cable wrench is reciprocal to the six
    revolutes and has power -1 on the cable joint."""
    rng = np.random.default_rng(6)
    pose = random_spatial_poses(rng, 1)[0]
    s = rails.home_sliders()
    w = ss.wrench_matrix6(rails, pose, s)
    fd = _fd_length_jacobian(rails, pose, s)
    for i in range(rails.n_cables):
        jac, names = se3.chain_twist_jacobian(rails, pose, s, i)
        assert jac.shape == (6, 8) and names[4] == f'cable{i + 1}'
        power = w[:, i] @ jac
        np.testing.assert_allclose(power[[1, 2, 3, 5, 6, 7]], 0.0, atol=1e-12)
        assert power[4] == pytest.approx(-1.0)
        assert power[0] == pytest.approx(w[:3, i] @ rails.rail_directions[:, i])  # c_i: a slider drags the chain
        twist = rng.normal(size=6)
        qdot = np.linalg.lstsq(jac[:, 1:], twist, rcond=None)[0]
        np.testing.assert_allclose(jac[:, 1:] @ qdot, twist, atol=1e-10)
        assert qdot[3] == pytest.approx(fd[i] @ twist, abs=1e-6)


@pytest.mark.parametrize('robot_name', ['ipanema_8', 'spatial_8prpr'])
def test_forward_kinematics_recovers_random_poses(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(7)
    s = robot.home_sliders()
    for pose in random_spatial_poses(rng, 5, angle=0.3):
        lengths = se3.cable_lengths(robot, pose, s)
        fk = se3.forward_kinematics(robot, lengths, s)
        assert fk.converged and fk.residual < 1e-9, fk
        assert fk.iterations <= 30
        np.testing.assert_allclose(se3.cable_lengths(robot, fk.pose, s), lengths, atol=1e-9)
        np.testing.assert_allclose(fk.pose[:3], pose[:3], atol=1e-6)
        np.testing.assert_allclose(se3.rotvec_to_matrix(fk.pose[3:]), se3.rotvec_to_matrix(pose[3:]), atol=1e-6)


def test_forward_kinematics_reports_failure(ipanema):
    with pytest.raises(Exception) as exc:
        se3.forward_kinematics(ipanema, np.full(8, 0.2), strict=True)
    assert 'no start converged' in str(exc.value) and exc.value.residual > 1e-3
    fk = se3.forward_kinematics(ipanema, np.full(8, 0.2))
    assert not fk.converged and fk.starts_tried == 9


def test_geometry_errors(ipanema):
    b = ipanema.attachments[:, 0]
    a = ipanema.rail_origins[:, 0]
    with pytest.raises(GeometryError, match='zero-length cable'):
        se3.spatial_geometry(ipanema, np.concatenate([a - b, np.zeros(3)]))
    with pytest.raises(InputError, match='sliders'):
        se3.spatial_geometry(load_robot('spatial_8prpr'), HOME, [0.0] * 3)


# ---------------------------------------------------------------------------------------------------
# statics
# ---------------------------------------------------------------------------------------------------

def test_gravity_wrench_and_box(ipanema):
    raw = spatial_robot_to_dict(ipanema)
    raw['platform']['center_of_gravity'] = [0.0, 0.0, -0.02]
    robot = spatial_robot_from_dict(raw, 'cog')
    pose = np.array([0.1, 0.2, 1.0, np.pi / 2, 0.0, 0.0])  # 90 deg about x: the CoG arm points along +y
    wg = ss.gravity_wrench(robot, pose)
    np.testing.assert_allclose(wg[:3], [0, 0, -98.1])
    np.testing.assert_allclose(wg[3:], np.cross([0, 0.02, 0], [0, 0, -98.1]), atol=1e-12)
    box = ss.gravity_box(robot, pose, [1, 1, 1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(box.mean(0), -wg)
    np.testing.assert_allclose(box[1] - box[0], [2, 2, 2, 0.2, 0.2, 0.2])


def test_platform_frame_rotates_forces_and_moments(ipanema):
    pose = np.array([0.2, -0.1, 1.1, 0.3, -0.2, 0.5])
    w = ss.wrench_matrix6(ipanema, pose)
    wp = ss.wrench_matrix6(ipanema, pose, frame='platform')
    rot = se3.rotvec_to_matrix(pose[3:])
    np.testing.assert_allclose(rot @ wp[:3], w[:3], atol=1e-12)
    np.testing.assert_allclose(rot @ wp[3:], w[3:], atol=1e-12)


def test_wrench_jacobian_rows_and_slider_equilibrium(rails):
    pose = np.array([0.3, 0.2, 1.1, 0.0, 0.1, 0.0])
    jac = ss.spatial_wrench_jacobian(rails, pose)
    assert jac.rows == ss.ROWS6 and jac.matrix.shape == (6, 16) and jac.equality_matrix.shape == (8, 16)
    np.testing.assert_array_equal(jac.matrix[:, 8:], 0.0)
    g = se3.spatial_geometry(rails, pose)
    # Slider equilibrium by virtual work: F_j along the rail balances the cable pull -T u on the carriage.
    for j in range(8):
        assert jac.equality_matrix[j, 8 + j] == 1.0
        assert jac.equality_matrix[j, j] == pytest.approx(-g.directions[:, j] @ rails.rail_directions[:, j])
    with pytest.raises(InputError, match='not unique in 6D'):
        ss.spatial_wrench_jacobian(rails, pose, formulation='paper')


# ---------------------------------------------------------------------------------------------------
# 6D capacity margin
# ---------------------------------------------------------------------------------------------------

def test_facet_normals_are_null_vectors():
    rng = np.random.default_rng(8)
    g = rng.normal(size=(3, 6, 7))
    normals, valid = ss.facet_normals(g)
    assert valid.all() and normals.shape == (3, 21, 6)
    for b in range(3):
        for s, sub in enumerate(ss._subsets(7)):
            np.testing.assert_allclose(normals[b, s] @ g[b][:, list(sub)], 0.0, atol=1e-12)
            null = np.linalg.svd(g[b][:, list(sub)].T)[2][-1]
            assert abs(abs(normals[b, s] @ null) - np.linalg.norm(normals[b, s])) < 1e-9


def _hull_margin(w, lo, hi, verts):
    """Reference: facets of the convex hull of the 2^m vertex images, min over facets and required vertices."""
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    pts = corners @ w.T
    hull = ConvexHull(pts)
    a, b = hull.equations[:, :6], -hull.equations[:, 6]
    return float(np.min(b[:, None] - a @ verts.T))


def test_margin_matches_convex_hull_facets(ipanema):
    rng = np.random.default_rng(9)
    robot = ipanema.with_tension_limits(7.2, 720.0)
    for pose in random_spatial_poses(rng, 3):
        w, lo, hi, _ = ss.spatial_aws_generators(robot, pose)
        for req in (None, ss.gravity_box(robot, pose, [5, 5, 5, 1, 1, 1])):
            verts = ss.required_vertices(req)
            ours = float(ss.capacity_margin6(w, lo, hi, req))
            assert ours == pytest.approx(_hull_margin(w, lo, hi, verts), rel=1e-7, abs=1e-7)


def test_margin_with_parallel_generators_matches_hull():
    """Two identical columns (a doubled cable) make many 5-subsets degenerate; they must be skipped."""
    rng = np.random.default_rng(10)
    w = rng.normal(size=(6, 7))
    w[:, 6] = 2.0 * w[:, 0]
    lo, hi = np.zeros(7), np.ones(7)
    req = w @ (0.5 * np.ones(7)) + rng.normal(scale=0.05, size=6)
    ours = float(ss.capacity_margin6(w, lo, hi, req))
    assert ours == pytest.approx(_hull_margin(w, lo, hi, req[None]), rel=1e-7, abs=1e-9)


def _lp_contains(w, lo, hi, wrench):
    res = linprog(np.zeros(w.shape[1]), A_eq=w, b_eq=wrench, bounds=list(zip(lo, hi)), method='highs')
    return res.status == 0


def test_margin_sign_agrees_with_lp_on_random_poses(ipanema):
    rng = np.random.default_rng(11)
    poses = random_spatial_poses(rng, 40, spread=(1.9, 1.4, 0.95), angle=0.6)
    req = np.array([0.0, 0.0, 98.1, 0.0, 0.0, 0.0])
    margins = ss.spatial_capacity_margin(ipanema, poses, required=req)
    agree = 0
    for pose, margin in zip(poses, margins):
        w, lo, hi, _ = ss.spatial_aws_generators(ipanema, pose)
        if abs(margin) < 1e-6:
            continue
        assert (margin > 0) == _lp_contains(w, lo, hi, req), (pose, margin)
        agree += 1
    assert agree >= 35 and np.any(margins > 0) and np.any(margins < 0)


def test_batched_margin_equals_single_pose(ipanema):
    rng = np.random.default_rng(12)
    poses = random_spatial_poses(rng, 7)
    batch = ss.spatial_capacity_margin(ipanema, poses.reshape(7, 6))
    singles = [float(ss.spatial_capacity_margin(ipanema, p)) for p in poses]
    np.testing.assert_allclose(batch, singles, rtol=1e-12)
    assert batch.shape == (7,)


def test_flat_and_empty_sets():
    rng = np.random.default_rng(13)
    w = rng.normal(size=(6, 8))
    w[5] = 0.0  # rank 5: flat AWS
    lo, hi = -np.ones(8), np.ones(8)
    assert float(ss.capacity_margin6(w, lo, hi, np.zeros(6))) == 0.0
    assert float(ss.capacity_margin6(w, lo, hi, [0, 0, 0, 0, 0, 1.0])) == -np.inf
    lo2 = lo.copy()
    lo2[3] = 2.0
    assert float(ss.capacity_margin6(rng.normal(size=(6, 8)), lo2, hi)) == -np.inf


def test_wrench_closure_and_feasibility(ipanema):
    closed = ss.spatial_wrench_closure(ipanema, HOME)
    assert bool(closed)
    # A robot with only 6 cables cannot be wrench-closed (it needs at least 7).
    raw = spatial_robot_to_dict(ipanema)
    raw['chains'] = raw['chains'][:6]
    six = spatial_robot_from_dict(raw, 'six')
    assert not bool(ss.spatial_wrench_closure(six, HOME))
    summary = ss.spatial_aws_summary(ipanema, HOME)
    assert summary['feasible'] and summary['wrench_closure'] and summary['capacity_margin'] > 0
    heavy = ss.spatial_feasible(ipanema, HOME, required=[0, 0, 1e5, 0, 0, 0])
    assert not bool(heavy)


def test_user_polytope_required_set(ipanema):
    verts = np.vstack([np.zeros(6), np.eye(6) * 50.0, -np.eye(6) * 50.0])
    box = np.stack([-50.0 * np.ones(6), 50.0 * np.ones(6)])
    m_poly = float(ss.spatial_capacity_margin(ipanema, HOME, required=verts))
    m_box = float(ss.spatial_capacity_margin(ipanema, HOME, required=box))
    m_zero = float(ss.spatial_capacity_margin(ipanema, HOME))
    assert m_box < m_poly < m_zero  # the cross-polytope lies inside the box
    with pytest.raises(InputError, match='required'):
        ss.required_vertices(np.zeros((2, 3)))


def test_sliders_narrow_tensions_and_move_the_margin(raw_rails):
    raw = copy.deepcopy(raw_rails)
    for ch in raw['chains']:
        ch['joints'][0]['force'] = [-100.0, 100.0]
    rails = spatial_robot_from_dict(raw, 'weak_sliders')
    pose = np.array([0.0, 0.0, 1.0, 0, 0, 0])
    _, lo, hi, _ = ss.spatial_aws_generators(rails, pose)
    g = se3.spatial_geometry(rails, pose)
    c = g.rail_projection
    # Each cable pulls its carriage along the rail with c T (|c| = 1 / 2.61 at home), and the 2 kg carriage
    # weighs 19.62 N down the vertical rail: F = c T + 19.62 N within +-100 N caps T.
    np.testing.assert_allclose(np.abs(c), 1.0 / np.linalg.norm([1.94, 1.44, 1.0]))
    np.testing.assert_allclose(ss.carriage_gravity(rails), -9.81)
    weight = 2.0 * 9.81
    np.testing.assert_allclose(hi, np.minimum(720.0, np.where(c > 0, 100.0 - weight, 100.0 + weight) / np.abs(c)))
    assert np.all(hi < 720.0)
    locked = rails.with_slider_status(['locked'] * 8)
    assert float(ss.spatial_capacity_margin(locked, pose)) > float(ss.spatial_capacity_margin(rails, pose))


# ---------------------------------------------------------------------------------------------------
# allocation 6 x n through TensionAllocator
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('robot_name', ['ipanema_8', 'spatial_8prpr'])
def test_allocation_holds_gravity(robot_name):
    robot = load_robot(robot_name)
    pose = np.array([0.3, -0.2, 1.1, 0.05, 0.0, 0.1])
    jac = ss.spatial_wrench_jacobian(robot, pose)
    wrench = -ss.gravity_wrench(robot, pose)
    problem = ss.spatial_allocation_problem(robot, pose, None, wrench)
    result = TensionAllocator().solve(problem)
    assert result.ok, result.status
    x = np.asarray(result.x)
    np.testing.assert_allclose(jac.matrix @ x, wrench, atol=1e-6)
    # Slider rows: F_j - c_i T_i = m_j (a_j - g . d) = 2 kg * 9.81 m/s^2 on the vertical rails.
    np.testing.assert_allclose(jac.equality_matrix @ x, 19.62 if robot.n_sliders else 0.0, atol=1e-6)
    assert np.all(x >= jac.lower - 1e-9) and np.all(x <= jac.upper + 1e-9)


def test_allocation_least_violation_for_an_infeasible_wrench(ipanema):
    jac = ss.spatial_wrench_jacobian(ipanema, HOME)
    problem = AllocationProblem.from_jacobian(jac, [0.0, 0.0, 1e5, 0.0, 0.0, 0.0])
    result = TensionAllocator().solve(problem)
    assert not result.ok
    x = np.asarray(result.x)
    assert np.all(x >= jac.lower - 1e-9) and np.all(x <= jac.upper + 1e-9)
    # every cable pulls its hardest upwards-relevant share: the achieved fz is the largest available
    assert (jac.matrix @ x)[2] > 0.9 * float(np.sum(np.maximum(jac.matrix[2], 0) * jac.upper[:8]))


@pytest.mark.parametrize('solver', ['daqp', 'quadprog', 'osqp', 'nullspace', 'closed_form'])
def test_every_solver_path_allocates_6xn_with_slider_rows(rails, solver):
    """The 6 x 16 problem of the rail robot (8 slider rows) through each solver of TensionAllocator."""
    pose = np.array([0.2, 0.1, 1.05, 0.02, -0.03, 0.01])
    jac = ss.spatial_wrench_jacobian(rails, pose)
    wrench = -ss.gravity_wrench(rails, pose)
    problem = ss.spatial_allocation_problem(rails, pose, None, wrench)
    result = TensionAllocator(solver).solve(problem)
    assert result.ok, (solver, result.status, result.message)
    x = np.asarray(result.x)
    np.testing.assert_allclose(jac.matrix @ x, wrench, atol=1e-5)
    np.testing.assert_allclose(jac.equality_matrix @ x, problem.equality_rhs, atol=1e-6)
    assert np.all(x >= jac.lower - 1e-7) and np.all(x <= jac.upper + 1e-7)
