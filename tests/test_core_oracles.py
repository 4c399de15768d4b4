"""Independent oracles for results that other tests compare against the library's own helpers.

Each expected value here is computed without the function under test: by hand for simple sets, by a
dense scan of the admissible values, or by a first-principles rotation, so a wrong centre, a wrong
bound or a wrong frame in the library cannot cancel out.
"""
import copy

import numpy as np
import pytest
import yaml

from rcdpr_ros.core.aws import (RequiredWrenchSet, as_required, aws_generators, capacity_margin, closure_intervals,
                                polytope, robot_capacity_margin, robot_wrench_closure)
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict
from rcdpr_ros.core.wrench import effective_tension_bounds, wrench_jacobian


def lab_variant(changes):
    """The lab robot with changed slider joints: ``changes[j] = {'force': ..., 'status': ...}``."""
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path('lab_4prpr').read_text()))
    for j, fields in changes.items():
        raw['chains'][j]['joints'][0].update(fields)
    return robot_from_dict(raw, source='lab_variant')


def rail_projection_by_hand(robot, pose, sliders):
    """``u_i . d_i`` from the exit points and attachments, without the library's geometry."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    out = []
    for i, chain in enumerate(robot.chains):
        rail = chain.slider.rail
        a = rail.origin + sliders[i] * rail.direction
        b = chain.attachment
        v = a - pose[:2] - np.array([c * b[0] - s * b[1], s * b[0] + c * b[1]])
        out.append(float(v @ rail.direction) / float(np.hypot(*v)))
    return np.array(out)


# ------------------------------------------------------------------------------------------------
# required wrench sets: the box against hand-computed centre, corners and margins
# ------------------------------------------------------------------------------------------------

def test_box_centre_half_widths_and_corners_are_the_hand_values():
    box = RequiredWrenchSet.box([1.0, -2.0, 0.5], [5.0, 6.0, 0.5])
    np.testing.assert_array_equal(box.center, [3.0, 2.0, 0.5])
    np.testing.assert_array_equal(box.half_widths, [2.0, 4.0, 0.0])
    corners = {tuple(v) for v in box.vertices()}
    assert corners == {(x, y, 0.5) for x in (1.0, 5.0) for y in (-2.0, 6.0)}
    same = as_required([[1.0, -2.0, 0.5], [5.0, 6.0, 0.5]])
    np.testing.assert_array_equal(same.center, box.center)
    np.testing.assert_array_equal(same.half_widths, box.half_widths)


def test_box_margin_in_a_cube_aws_is_the_distance_to_the_nearest_face():
    # W = I over [-1, 1]^3: the AWS is the unit cube, facets x_a = +-1. A box with centre c and half
    # widths h has margin min_a (1 - |c_a| - h_a), here min(0.7, 0.7, 0.65) = 0.65.
    w, lo, hi = np.eye(3), -np.ones(3), np.ones(3)
    box = RequiredWrenchSet.box([0.1, -0.3, 0.25], [0.3, 0.1, 0.35])
    assert capacity_margin(w, lo, hi, box) == pytest.approx(0.65, abs=1e-12)
    assert polytope(w, lo, hi).capacity_margin(box) == pytest.approx(0.65, abs=1e-12)
    # shifted centre: the nearest face changes
    assert capacity_margin(w, lo, hi, [[0.5, -0.3, 0.25], [0.7, 0.1, 0.35]]) == pytest.approx(0.3, abs=1e-12)
    # a box sticking out by 0.2 N along -y
    assert capacity_margin(w, lo, hi, [[0.0, -1.2, 0.0], [0.1, 0.0, 0.1]]) == pytest.approx(-0.2, abs=1e-12)


def test_point_margin_with_unequal_bounds_uses_the_interval_midpoints():
    # AWS = [0, 2] x [-1, 3] x [-0.5, 0.5]; distance of (1.5, 0, 0) to the nearest face is 0.5.
    w = np.eye(3)
    lo, hi = np.array([0.0, -1.0, -0.5]), np.array([2.0, 3.0, 0.5])
    assert capacity_margin(w, lo, hi, [1.5, 0.0, 0.0]) == pytest.approx(0.5, abs=1e-12)
    assert capacity_margin(w, lo, hi, [1.0, 1.0, 0.0]) == pytest.approx(0.5, abs=1e-12)
    assert capacity_margin(w, lo, hi, [1.0, 1.0, 0.45]) == pytest.approx(0.05, abs=1e-12)


# ------------------------------------------------------------------------------------------------
# effective tension bounds where the slider force limits bind
# ------------------------------------------------------------------------------------------------

def scanned_interval(robot, c, acc, i, j, samples=200001):
    """Admissible tensions of cable ``i`` (slider ``j``) by a dense scan of [T_min, T_max]."""
    t = np.linspace(robot.tension_min[i], robot.tension_max[i], samples)
    f = c * t + robot.slider_mass[j] * acc
    ok = (f >= robot.slider_force_min[j]) & (f <= robot.slider_force_max[j])
    return (t[ok].min(), t[ok].max(), t[1] - t[0]) if ok.any() else None


@pytest.mark.parametrize('accel', [None, (2.0, -1.5, 0.0, 0.0), (-3.0, 4.0, 1.0, 0.0)])
def test_active_slider_force_limits_cap_the_tension_as_a_scan_finds(accel):
    # slider 1 must push (F >= 5 N), slider 2 must pull (F <= -3 N): both caps bind at this pose
    robot = lab_variant({0: {'force': [5.0, 40.0]}, 1: {'force': [-40.0, -3.0]}})
    pose, sliders = np.array([0.1, -0.05, 0.1]), np.array([0.5, -0.6, -0.2, 0.7])
    c = rail_projection_by_hand(robot, pose, sliders)
    assert c[0] > 0.1 and c[1] < -0.1
    lo, hi = effective_tension_bounds(robot, cable_geometry(robot, pose, sliders), accel)
    acc = np.zeros(4) if accel is None else np.asarray(accel)
    bound_hit = 0
    for i in range(4):
        scan = scanned_interval(robot, c[i], acc[i], i, i)
        assert scan is not None
        t_lo, t_hi, step = scan
        assert lo[i] == pytest.approx(t_lo, abs=step) and hi[i] == pytest.approx(t_hi, abs=step)
        bound_hit += lo[i] > robot.tension_min[i] + 1.0 or hi[i] < robot.tension_max[i] - 1.0
    assert bound_hit >= 2


def test_a_cable_perpendicular_to_its_rail():
    # Cable 1 is perpendicular to its (horizontal) rail when its exit point is straight above its
    # attachment: then its slider feels no cable force and needs F = m a only.
    pushing = lab_variant({0: {'force': [5.0, 40.0]}})       # 0 N is outside [5, 40] N
    plain = load_robot('lab_4prpr')                             # 0 N is inside [-40, 40] N
    passive = lab_variant({0: {'status': 'passive'}})
    sliders = np.array([0.3, -0.5, -0.5, 0.5])
    pose = np.array([0.3 - 0.2, 0.0, 0.0])                      # attachment (0.2, 0.15) under x = 0.3
    g = cable_geometry(plain, pose, sliders)
    assert abs(g.rail_projection[0]) < 1e-15
    lo, hi = effective_tension_bounds(plain, g)
    assert (lo[0], hi[0]) == (0.5, 100.0)                      # any tension: F = 0 balances the carriage
    lo, hi = effective_tension_bounds(plain, g, [0.0, 0.0, 0.0, 0.0])
    assert (lo[0], hi[0]) == (0.5, 100.0)
    lo, hi = effective_tension_bounds(pushing, cable_geometry(pushing, pose, sliders))
    assert lo[0] > hi[0]                                       # F = 0 is needed and not allowed: empty
    lo, hi = effective_tension_bounds(pushing, cable_geometry(pushing, pose, sliders), [4.0, 0.0, 0.0, 0.0])
    assert (lo[0], hi[0]) == (0.5, 100.0)                      # F = m a = 6 N is allowed
    lo, hi = effective_tension_bounds(passive, cable_geometry(passive, pose, sliders))
    assert (lo[0], hi[0]) == (0.5, 100.0)                      # a passive slider holds a perpendicular cable
    lo, hi = effective_tension_bounds(passive, cable_geometry(passive, pose + [0.05, 0.0, 0.0], sliders))
    assert lo[0] > hi[0]                                       # ... and no other (T_min = 0.5 N > 0)


# ------------------------------------------------------------------------------------------------
# the paper formulation in the world frame
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('name', ['paper_4prpr', 'paper_3rpr_1prpr'])
def test_paper_world_frame_rotates_the_force_rows(name):
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    poses = np.column_stack([rng.uniform(-0.1, 0.1, 5), rng.uniform(-0.1, 0.1, 5), rng.uniform(-0.6, 0.6, 5)])
    mats_p, lo_p, hi_p, names = aws_generators(robot, poses, formulation='paper', frame='platform')
    mats_w, lo_w, hi_w, names_w = aws_generators(robot, poses, formulation='paper', frame='world')
    assert names_w == names
    np.testing.assert_array_equal(lo_w, lo_p)
    np.testing.assert_array_equal(hi_w, hi_p)
    for k, pose in enumerate(poses):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        np.testing.assert_allclose(mats_w[k], rot @ mats_p[k], atol=1e-14)
        jac = wrench_jacobian(robot, pose, formulation='paper', frame='world')
        assert jac.frame == 'world'
        np.testing.assert_allclose(jac.matrix, rot @ wrench_jacobian(robot, pose, formulation='paper').matrix,
                                   atol=1e-14)
        # rotating the force plane is an isometry: the margin of w (world) is that of R^T w (platform)
        w_world = np.array([0.02, -0.03, 0.001])
        m_world = robot_capacity_margin(robot, pose, formulation='paper', frame='world', required=w_world)
        m_plat = robot_capacity_margin(robot, pose, formulation='paper', required=rot.T @ w_world)
        assert m_world == pytest.approx(float(m_plat), abs=1e-12)


# ------------------------------------------------------------------------------------------------
# closure intervals away from the frame centre
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('position', [(0.12, -0.04), (-0.05, 0.1)])
def test_closure_intervals_away_from_the_origin_match_a_direct_scan(position):
    robot = load_robot('paper_4rpr')
    intervals = closure_intervals(robot, position, samples=181, tol=1e-6)
    assert intervals, 'expected some orientations with wrench closure'
    phis = np.linspace(-np.pi / 2, np.pi / 2, 2001)
    poses = np.column_stack([np.full_like(phis, position[0]), np.full_like(phis, position[1]), phis])
    closed = robot_wrench_closure(robot, poses)
    inside = np.zeros_like(closed)
    for a, b in intervals:
        inside |= (phis >= a) & (phis <= b)
    near_edge = np.zeros_like(closed)
    for a, b in intervals:
        near_edge |= (np.abs(phis - a) < 1e-5) | (np.abs(phis - b) < 1e-5)
    assert np.array_equal(closed[~near_edge], inside[~near_edge])
    # every interior edge is a real change of closure, within the bisection tolerance
    for a, b in intervals:
        for edge, sign in ((a, -1.0), (b, 1.0)):
            if abs(abs(edge) - np.pi / 2) < 1e-9:
                continue
            probe = np.array([[position[0], position[1], edge - sign * 1e-4],
                              [position[0], position[1], edge + sign * 1e-4]])
            assert robot_wrench_closure(robot, probe).tolist() == [True, False]


# ------------------------------------------------------------------------------------------------
# the paper's columns from its own joint angles, on rails that are not along x
# ------------------------------------------------------------------------------------------------

def paper_columns_from_joint_angles(robot, pose, sliders):
    """The paper's printed columns (section 3.2) from the joint values ``gamma``, ``theta2``, ``l3``
    of :func:`inverse_kinematics`, oriented so the cable force pulls along the cable."""
    from rcdpr_ros.core.kinematics import inverse_kinematics
    j = inverse_kinematics(robot, pose, sliders)
    g, t2, l3 = j.gamma, j.theta2, j.l3
    x, y = j.contact
    case2 = np.array([-np.cos(g), np.sin(g), x * np.sin(g) + y * np.cos(g)])
    cable3 = np.array([-np.sin(g + t2), -np.cos(g + t2), l3 * np.cos(t2) - x * np.cos(g + t2) + y * np.sin(g + t2)])
    towards_exit = np.array([-np.cos(g), np.sin(g)])        # attachment -> exit point in {O}
    cable3 = cable3 * np.where(np.sum(cable3[:2] * towards_exit, axis=0) < 0, -1.0, 1.0)
    slider = np.array([-np.sin(g), -np.cos(g), l3 - x * np.cos(g) + y * np.sin(g)])
    return case2, cable3, slider


@pytest.mark.parametrize('statuses', [('active',) * 4, ('active', 'locked', 'passive', 'active')])
def test_paper_columns_on_slanted_rails_match_the_printed_formulas(statuses):
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path('paper_4prpr').read_text()))
    for k, (direction, status) in enumerate(zip(([0.8, 0.6], [0.6, -0.8], [-0.28, 0.96], [1.0, 0.0]), statuses)):
        raw['chains'][k]['joints'][0]['rail']['direction'] = direction
        raw['chains'][k]['joints'][0]['rail']['home'] = 0.1 if k % 2 == 0 else -0.1
        raw['chains'][k]['joints'][0]['status'] = status
    robot = robot_from_dict(raw, source='slanted')
    sliders = np.array([0.05, -0.04, 0.03, 0.1])
    for pose in (np.array([0.05, -0.03, 0.2]), np.array([-0.08, 0.06, -0.4])):
        mat = wrench_jacobian(robot, pose, sliders, formulation='paper').matrix
        case2, cable3, slider = paper_columns_from_joint_angles(robot, pose, sliders)
        for i, status in enumerate(statuses):
            expected = case2[:, i] if status == 'locked' else cable3[:, i]
            np.testing.assert_allclose(mat[:, i], expected, atol=1e-12)
        active = [i for i, st in enumerate(statuses) if st == 'active']
        np.testing.assert_allclose(mat[:, 4:], slider[:, active], atol=1e-12)
