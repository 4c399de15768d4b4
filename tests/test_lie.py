"""SE(2) tools and the per-chain twist Jacobians of the paper (section 3), incl. the Case-1 rank claims."""
import dataclasses
from itertools import combinations

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from rcdpr_ros.core import lie
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict

from problems import random_configuration

ROBOTS = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr')


def random_se2(rng):
    return lie.se2(*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi))


def test_adjoint_is_a_homomorphism_and_inverts():
    rng = np.random.default_rng(10)
    for _ in range(20):
        g, h = random_se2(rng), random_se2(rng)
        assert np.allclose(lie.adjoint(g @ h), lie.adjoint(g) @ lie.adjoint(h), atol=1e-14)
        assert np.allclose(lie.adjoint(lie.se2_inverse(g)), np.linalg.inv(lie.adjoint(g)), atol=1e-13)
        assert np.allclose(lie.se2_inverse(g) @ g, np.eye(3), atol=1e-14)
        # Ad_g t is the vee of g hat(t) g^-1 (the definition of the adjoint action).
        t = rng.normal(size=3)
        assert np.allclose(lie.adjoint(g) @ t, lie.twist_vee(g @ lie.twist_hat(t) @ lie.se2_inverse(g)))


def test_exp_twist_matches_the_matrix_exponential():
    rng = np.random.default_rng(11)
    for _ in range(20):
        t = rng.normal(size=3)
        theta = rng.uniform(-2, 2)
        assert np.allclose(lie.exp_twist(t, theta), expm(lie.twist_hat(t) * theta), atol=1e-12)
        assert np.allclose(lie.twist_vee(lie.twist_hat(t)), t)
    # Pure translation branch.
    assert np.allclose(lie.exp_twist([0.3, -0.2, 0.0], 2.0), lie.se2(0.6, -0.4, 0.0))
    # A revolute joint at q: spatial twist (q_y, -q_x, 1) rotates about q.
    q = np.array([0.4, -0.7])
    g = lie.exp_twist([q[1], -q[0], 1.0], 0.9)
    assert np.allclose(g[:2, :2] @ q + g[:2, 2], q)


@pytest.mark.parametrize('name', ROBOTS)
def test_chain_jacobian_matches_finite_differences_and_the_printed_matrix(name):
    robot = load_robot(name)
    rng = np.random.default_rng(12)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng)
        for i in range(robot.n_cables):
            model = lie.chain_model(robot, pose, sliders, i)
            assert model.joint_types == 'PRPR'
            jac = lie.chain_body_jacobian(model)
            assert jac.shape == (3, 4)
            assert np.allclose(jac, lie.body_jacobian_finite_difference(model), rtol=0, atol=1e-7)
            l1, theta2, l3, gamma = model.q
            printed = lie.paper_body_jacobian(l3, theta2, gamma, *model.contact)
            assert np.allclose(jac, printed, rtol=0, atol=1e-13)
            # The chain closes on the platform: g_{P O} = se2(pose).
            assert np.allclose(lie.chain_pose(model), lie.se2(*pose), atol=1e-13)


def test_rpr_chain_model():
    data = yaml.safe_load(resolve_robot_path('paper_4prpr').read_text())
    data['chains'][0] = {'name': 'chain1', 'joints': [
        {'name': 'pivot1', 'type': 'R', 'status': 'passive', 'anchor': [0.5, 0.5]},
        {'name': 'cable1', 'type': 'P', 'status': 'active', 'tension': [0.0, 1.0]},
        {'name': 'contact1', 'type': 'R', 'status': 'passive', 'attachment': [0.195, 0.08]}]}
    robot = robot_from_dict(data)
    rng = np.random.default_rng(13)
    for _ in range(5):
        pose, sliders = random_configuration(robot, rng)
        model = lie.chain_model(robot, pose, sliders, 0)
        assert model.joint_types == 'RPR' and model.q.shape == (3,)
        jac = lie.chain_body_jacobian(model)
        assert np.allclose(jac, lie.body_jacobian_finite_difference(model), atol=1e-7)
        assert np.allclose(lie.chain_pose(model), lie.se2(*pose), atol=1e-13)
        # An RPR chain is a "proper" 3-DOF chain: its Jacobian is the printed one without l1.
        theta2, l3, gamma = model.q
        assert np.allclose(jac, lie.paper_body_jacobian(l3, theta2, gamma, *model.contact)[:, 1:], atol=1e-13)
        assert np.linalg.matrix_rank(jac) == 3


def test_structure_jacobian_columns_are_joint_twists_in_the_base_frame():
    robot = load_robot('paper_4prpr')
    model = lie.chain_model(robot, [0.05, -0.02, 0.1], None, 1)
    js = lie.chain_spatial_jacobian(model)
    frames = lie.chain_frames(model)
    # Slider along the rail (base x); the pivot revolute sits at the exit point (l1, 0) of S1.
    assert np.allclose(js[:, 0], [1.0, 0.0, 0.0])
    pivot = frames[1][:2, 2]
    assert np.allclose(pivot, [model.q[0], 0.0])
    assert np.allclose(js[:, 1], [pivot[1], -pivot[0], 1.0])
    contact = frames[3][:2, 2]
    assert np.allclose(js[:, 3], [contact[1], -contact[0], 1.0])


# ----- Case 1: passive accommodation --------------------------------------------------------------------

NAMES = ('l1', 'theta2', 'l3', 'gamma')


def dependent_triples(jac, tol=1e-12):
    return [tuple(NAMES[c] for c in cols) for cols in combinations(range(4), 3)
            if abs(np.linalg.det(jac[:, cols])) < tol]


def test_case1_generic_rank_is_three():
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(14)
    for _ in range(20):
        pose, sliders = random_configuration(robot, rng)
        report = lie.accommodation_report(robot, pose, sliders)
        assert np.array_equal(report.ranks, [3, 3, 3, 3])
        assert report.dependent_triples == [[], [], [], []]
        assert not report.singular.any()


def test_case1_cable_along_the_rail_keeps_rank_three():
    """theta2 = 0 (mod pi): the paper claims rank 2; in fact two triples become dependent, rank stays 3."""
    robot = load_robot('paper_4prpr')
    # Platform top edge on the top rail: cables 1 and 2 lie along it.
    pose = [0.0, 0.5 - 0.08, 0.0]
    report = lie.accommodation_report(robot, pose)
    assert report.singular.tolist() == [True, True, False, False]
    assert report.ranks.tolist() == [3, 3, 3, 3]
    for i in (0, 1):
        assert report.dependent_triples[i] == [('l1', 'theta2', 'l3'), ('l1', 'l3', 'gamma')]
        jac = lie.chain_body_jacobian(lie.chain_model(robot, pose, None, i))
        sv = np.linalg.svd(jac, compute_uv=False)
        assert sv[2] > 0.1  # far from rank 2
        assert np.allclose(jac[:, 0], jac[:, 2] * np.sign(jac[:, 0] @ jac[:, 2]))  # slider || cable


def test_case1_zero_cable_length_keeps_rank_three_and_both_give_rank_two():
    robot = load_robot('paper_4prpr')
    model = lie.chain_model(robot, [0.1, -0.05, 0.2], None, 0)
    l1, theta2, l3, gamma = model.q
    assert abs(np.sin(theta2)) > 0.3
    short = dataclasses.replace(model, q=np.array([l1, theta2, 0.0, gamma]))
    jac = lie.chain_body_jacobian(short)
    assert np.allclose(jac, lie.body_jacobian_finite_difference(short), atol=1e-7)
    assert np.linalg.matrix_rank(jac, tol=1e-9) == 3
    assert np.linalg.svd(jac, compute_uv=False)[2] > 0.1
    assert dependent_triples(jac) == [('l1', 'theta2', 'gamma'), ('theta2', 'l3', 'gamma')]
    assert np.allclose(jac[:, 1], jac[:, 3])  # pivot and contact revolutes coincide
    both = dataclasses.replace(model, q=np.array([l1, 0.0, 0.0, gamma]))
    jac = lie.chain_body_jacobian(both)
    assert np.linalg.matrix_rank(jac, tol=1e-9) == 2
    assert np.linalg.svd(jac, compute_uv=False)[2] < 1e-12
    assert len(dependent_triples(jac)) == 4
    # The printed closed form says the same.
    assert np.linalg.matrix_rank(lie.paper_body_jacobian(0.3, 0.0, 0.4, 0.195, 0.08), tol=1e-9) == 3
    assert np.linalg.matrix_rank(lie.paper_body_jacobian(0.0, 0.7, 0.4, 0.195, 0.08), tol=1e-9) == 3
    assert np.linalg.matrix_rank(lie.paper_body_jacobian(0.0, 0.0, 0.4, 0.195, 0.08), tol=1e-9) == 2
