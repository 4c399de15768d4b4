"""Cable geometry, inverse and forward kinematics, length Jacobians (against finite differences)."""
import numpy as np
import pytest

from rcdpr_ros.core.errors import GeometryError, InputError, KinematicsError
from rcdpr_ros.core.kinematics import (cable_geometry, cable_lengths, cold_start_poses, forward_kinematics,
                                       inverse_kinematics, length_jacobian, rotation, slider_length_jacobian,
                                       wrap_angle)
from rcdpr_ros.core.robot import load_robot

from problems import random_configuration

ROBOTS = ('paper_4prpr', 'lab_4prpr')


def independent_lengths(robot, pose, sliders):
    """Cable lengths from first principles: exit point on its rail, attachment rotated into the world."""
    out = []
    j = 0
    for chain in robot.chains:
        if chain.slider is None:
            a = chain.anchor
        else:
            a = chain.slider.rail.origin + sliders[j] * chain.slider.rail.direction
            j += 1
        c, s = np.cos(pose[2]), np.sin(pose[2])
        b = np.array([c * chain.attachment[0] - s * chain.attachment[1],
                      s * chain.attachment[0] + c * chain.attachment[1]])
        out.append(np.linalg.norm(a - pose[:2] - b))
    return np.array(out)


@pytest.mark.parametrize('name', ROBOTS)
def test_cable_lengths_match_first_principles(name):
    robot = load_robot(name)
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose, sliders = random_configuration(robot, rng)
        assert np.allclose(cable_lengths(robot, pose, sliders), independent_lengths(robot, pose, sliders),
                           rtol=0, atol=1e-14)
        g = cable_geometry(robot, pose, sliders)
        assert np.allclose(np.hypot(*g.directions), 1.0)
        # Directions point from the attachment to the exit point.
        attach = pose[:2, None] + g.arms
        assert np.allclose(attach + g.lengths * g.directions, g.exit_points, atol=1e-14)
        assert np.allclose(g.moments, g.arms[0] * g.directions[1] - g.arms[1] * g.directions[0])
        assert np.allclose(g.rail_projection, np.sum(g.directions * robot.rail_directions, axis=0))


@pytest.mark.parametrize('name', ROBOTS)
def test_ik_fk_round_trip_from_a_perturbed_start(name):
    robot = load_robot(name)
    rng = np.random.default_rng(2)
    iterations = []
    for _ in range(25):
        pose, sliders = random_configuration(robot, rng)
        lengths = cable_lengths(robot, pose, sliders)
        start = pose + rng.normal(scale=[0.03, 0.03, 0.05])
        fk = forward_kinematics(robot, lengths, sliders, initial_pose=start)
        assert fk.converged
        assert np.allclose(fk.pose, pose, rtol=0, atol=1e-9), (fk.pose, pose)
        assert 0.0 <= fk.residual < 1e-10
        assert 1 <= fk.iterations <= 25   # converges fast from 3 cm / 0.05 rad off (4-16 seen; cap 50)
        iterations.append(fk.iterations)
    assert max(iterations) > 1  # the start really was off


def test_fk_default_start_and_angle_wrapping():
    robot = load_robot('paper_4prpr')
    pose = np.array([0.05, -0.03, 0.2])
    fk = forward_kinematics(robot, cable_lengths(robot, pose))  # from the frame centre, home sliders
    assert np.allclose(fk.pose, pose, atol=1e-9)
    # A start one turn away converges to the same pose, reported in (-pi, pi].
    fk = forward_kinematics(robot, cable_lengths(robot, pose), initial_pose=pose + [0.0, 0.0, 2 * np.pi])
    assert np.allclose(fk.pose, pose, atol=1e-9)


def test_fk_cold_start_does_not_stop_in_a_local_minimum():
    """From the frame centre this case used to converge 26 mm / 16 mrad off with residual 7.8e-5 m."""
    robot = load_robot('paper_4prpr')
    pose = np.array([-0.075, 0.0, -0.3])
    sliders = robot.slider_travel_min + np.array([0.9375, 0.40625, 0.0625, 0.375]) * \
        (robot.slider_travel_max - robot.slider_travel_min)
    lengths = cable_lengths(robot, pose, sliders)
    fk = forward_kinematics(robot, lengths, sliders)
    assert np.allclose(fk.pose, pose, atol=1e-9) and fk.residual < 1e-12
    starts = cold_start_poses(robot, lengths, sliders)
    assert starts.shape == (3, 3) and np.abs(starts[0] - pose).max() < 0.05   # keep=3 distinct minima, best first
    # Random cold starts over the workspace all land on the true pose.
    rng = np.random.default_rng(7)
    for _ in range(30):
        pose, sliders = random_configuration(robot, rng)
        fk = forward_kinematics(robot, cable_lengths(robot, pose, sliders), sliders)
        assert np.allclose(fk.pose, pose, atol=1e-8)


def test_fk_validates_its_settings():
    robot = load_robot('lab_4prpr')
    lengths = cable_lengths(robot, [0.1, 0.0, 0.0])
    for kwargs in ({'max_iterations': 'x'}, {'max_iterations': 0}, {'max_iterations': True},
                   {'tolerance': np.nan}, {'tolerance': -1.0}, {'residual_limit': np.nan}, {'residual_limit': 'x'}):
        with pytest.raises(InputError, match=list(kwargs)[0]):
            forward_kinematics(robot, lengths, **kwargs)


def test_fk_reports_inconsistent_lengths():
    robot = load_robot('paper_4prpr')
    lengths = cable_lengths(robot, [0.0, 0.0, 0.0])
    lengths[0] += 0.05  # four lengths, three unknowns: no pose fits
    with pytest.raises(KinematicsError) as info:
        forward_kinematics(robot, lengths)
    err = info.value
    assert 'did not converge' in str(err) and 'residual' in str(err)
    assert err.residual > 1e-3 and err.iterations >= 1
    # A generous residual limit accepts the least-squares pose and reports its residual.
    fk = forward_kinematics(robot, lengths, residual_limit=0.05)
    assert fk.residual == pytest.approx(err.residual, rel=1e-6)
    assert np.allclose(cable_lengths(robot, fk.pose) - lengths, 0.0, atol=0.05)
    assert np.max(np.abs(cable_lengths(robot, fk.pose) - lengths)) == pytest.approx(fk.residual)


def test_fk_input_errors():
    robot = load_robot('paper_4prpr')
    with pytest.raises(InputError, match='lengths: must be > 0'):
        forward_kinematics(robot, [0.5, 0.5, -0.1, 0.5])
    with pytest.raises(InputError, match=r'lengths: expected shape \(\.\.\., 4\)'):
        forward_kinematics(robot, [0.5, 0.5, 0.5])
    with pytest.raises(InputError, match='one set of lengths'):
        forward_kinematics(robot, np.ones((2, 4)))
    with pytest.raises(InputError, match='initial_pose: contains non-finite value nan'):
        forward_kinematics(robot, np.full(4, 0.5), initial_pose=[0.0, np.nan, 0.0])


def test_geometry_input_errors():
    robot = load_robot('paper_4prpr')
    with pytest.raises(InputError, match='pose: contains non-finite value inf'):
        cable_geometry(robot, [0.0, np.inf, 0.0])
    with pytest.raises(InputError, match=r'pose: expected shape \(\.\.\., 3\), got \(2,\)'):
        cable_geometry(robot, [0.0, 0.0])
    with pytest.raises(InputError, match=r'sliders: expected shape \(\.\.\., 4\)'):
        cable_geometry(robot, [0.0, 0.0, 0.0], [0.1, 0.2])
    with pytest.raises(InputError, match='pose: not numeric'):
        cable_geometry(robot, ['a', 0.0, 0.0])
    # The platform corner on the exit point: the cable direction is undefined.
    with pytest.raises(GeometryError, match='cable cable1: zero length'):
        cable_geometry(robot, [0.5 - 0.195, 0.5 - 0.08, 0.0])


@pytest.mark.parametrize('name', ROBOTS)
def test_length_jacobian_matches_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(15):
        pose, sliders = random_configuration(robot, rng)
        jac = length_jacobian(robot, pose, sliders)
        fd = np.stack([(cable_lengths(robot, pose + eps * e, sliders) - cable_lengths(robot, pose - eps * e, sliders))
                       / (2 * eps) for e in np.eye(3)], axis=-1)
        assert jac.shape == (4, 3)
        assert np.allclose(jac, fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize('name', ROBOTS)
def test_slider_length_jacobian_matches_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(15):
        pose, sliders = random_configuration(robot, rng)
        jac = slider_length_jacobian(robot, pose, sliders)
        fd = np.stack([(cable_lengths(robot, pose, sliders + eps * e) - cable_lengths(robot, pose, sliders - eps * e))
                       / (2 * eps) for e in np.eye(robot.n_sliders)], axis=-1)
        assert jac.shape == (4, 4)
        assert np.allclose(jac, fd, rtol=0, atol=1e-8)
        # Each cable depends only on its own slider.
        assert np.allclose(jac[~np.eye(4, dtype=bool)], 0.0)


def test_batched_shapes_match_single_configurations():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(5)
    configs = [random_configuration(robot, rng) for _ in range(12)]
    poses = np.array([p for p, _ in configs]).reshape(3, 4, 3)
    sliders = np.array([s for _, s in configs]).reshape(3, 4, 4)
    g = cable_geometry(robot, poses, sliders)
    assert g.exit_points.shape == (3, 4, 2, 4) and g.directions.shape == (3, 4, 2, 4)
    assert g.lengths.shape == (3, 4, 4) and g.moments.shape == (3, 4, 4)
    jac = length_jacobian(robot, poses, sliders)
    sjac = slider_length_jacobian(robot, poses, sliders)
    assert jac.shape == (3, 4, 4, 3) and sjac.shape == (3, 4, 4, 4)
    for k, (pose, s) in enumerate(configs):
        a, b = divmod(k, 4)
        single = cable_geometry(robot, pose, s)
        assert np.array_equal(g.lengths[a, b], single.lengths)
        assert np.array_equal(g.directions[a, b], single.directions)
        assert np.array_equal(g.rail_projection[a, b], single.rail_projection)
        assert np.array_equal(jac[a, b], length_jacobian(robot, pose, s))
        assert np.array_equal(sjac[a, b], slider_length_jacobian(robot, pose, s))
    # One slider set broadcast over many poses.
    lengths = cable_lengths(robot, poses, sliders[0, 0])
    assert lengths.shape == (3, 4, 4)
    assert np.allclose(lengths[2, 3], cable_lengths(robot, poses[2, 3], sliders[0, 0]))


def test_inverse_kinematics_angles():
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(6)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng)
        ij = inverse_kinematics(robot, pose, sliders)
        g = cable_geometry(robot, pose, sliders)
        # Direction attachment -> exit point in the platform frame is (-cos gamma, sin gamma).
        body = rotation(-pose[2]) @ g.directions
        assert np.allclose(body, [-np.cos(ij.gamma), np.sin(ij.gamma)])
        # Rail angle + theta2 + gamma = phi (mod 2 pi): the chain closes on the platform orientation.
        rail = np.arctan2(robot.rail_directions[1], robot.rail_directions[0])
        assert np.allclose(wrap_angle(rail + ij.theta2 + ij.gamma - pose[2]), 0.0, atol=1e-12)
        assert np.allclose(ij.l1, sliders) and np.allclose(ij.l3, g.lengths)
    with pytest.raises(InputError, match='one pose'):
        inverse_kinematics(robot, np.zeros((2, 3)))


def test_rotation_and_wrap_angle():
    phi = np.array([0.3, -2.0, 7.0])
    r = rotation(phi)
    assert r.shape == (3, 2, 2)
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(2))
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(rotation(0.25) @ rotation(0.5), rotation(0.75))
    w = wrap_angle([np.pi, -np.pi, 3 * np.pi + 0.1, -0.2])
    assert np.allclose(w, [np.pi, np.pi, -np.pi + 0.1, -0.2])
