"""Wrench Jacobians: the ``statics`` model (two-force cables + slider equilibrium) and the ``paper`` one."""
import numpy as np
import pytest
from scipy.optimize import linprog

from rcdpr_ros.core import lie
from rcdpr_ros.core.aws import available_wrench_set
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.kinematics import cable_lengths
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import (effective_tension_bounds, paper_case, paper_wrench_matrix, wrench_jacobian,
                                   wrench_matrix)

from problems import random_configuration


def first_principles(robot, pose, sliders):
    """Unit vectors attachment -> exit point and rail directions, per chain, without the library."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    u, d, arms = [], [], []
    for j, chain in enumerate(robot.chains):
        rail = chain.slider.rail
        a = rail.origin + sliders[robot.slider_chains.index(j)] * rail.direction
        b = np.array([c * chain.attachment[0] - s * chain.attachment[1],
                      s * chain.attachment[0] + c * chain.attachment[1]])
        v = a - pose[:2] - b
        u.append(v / np.linalg.norm(v))
        d.append(rail.direction)
        arms.append(b)
    return np.array(u), np.array(d), np.array(arms)


def feasible(matrix, lower, upper, wrench, a_eq=None, b_eq=None):
    """LP feasibility of ``matrix x = wrench`` with ``lower <= x <= upper`` (and ``a_eq x = b_eq``)."""
    a = matrix if a_eq is None or len(a_eq) == 0 else np.vstack([matrix, a_eq])
    b = wrench if a_eq is None or len(a_eq) == 0 else np.concatenate([wrench, b_eq])
    res = linprog(np.zeros(matrix.shape[1]), A_eq=a, b_eq=b, bounds=list(zip(lower, upper)), method='highs')
    assert res.status in (0, 2), res.message
    return res.status == 0


# ----- statics -----------------------------------------------------------------------------------------

@pytest.mark.parametrize('name', ['paper_4prpr', 'lab_4prpr'])
def test_statics_satisfies_virtual_work(name):
    """W_world = -(dl/dpose)^T: a tension does work against the cable's own length change."""
    robot = load_robot(name)
    rng = np.random.default_rng(20)
    eps = 1e-6
    for _ in range(15):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        w = wrench_jacobian(robot, pose, sliders, frame='world').matrix[:, :robot.n_cables]
        dl = np.stack([(cable_lengths(robot, pose + eps * e, sliders) - cable_lengths(robot, pose - eps * e, sliders))
                       / (2 * eps) for e in np.eye(3)], axis=-1)
        assert np.allclose(w, -dl.T, rtol=0, atol=1e-8)


def test_statics_columns_from_first_principles_and_frames():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(21)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        u, _, arms = first_principles(robot, pose, sliders)
        world = wrench_matrix(robot, pose, sliders, frame='world')
        assert np.allclose(world[:2], u.T)
        assert np.allclose(world[2], arms[:, 0] * u[:, 1] - arms[:, 1] * u[:, 0])
        platform = wrench_matrix(robot, pose, sliders, frame='platform')
        c, s = np.cos(pose[2]), np.sin(pose[2])
        assert np.allclose(platform[:2], np.array([[c, s], [-s, c]]) @ world[:2])
        assert np.allclose(platform[2], world[2])
        jac = wrench_jacobian(robot, pose, sliders)  # statics, platform frame by default
        assert jac.formulation == 'statics' and jac.frame == 'platform'
        assert np.allclose(jac.matrix[:, :4], platform)
        assert np.allclose(jac.matrix[:, 4:], 0.0)  # slider forces add no platform wrench


def test_statics_cable_wrench_is_reciprocal_to_both_revolutes_but_not_to_the_slider():
    """Lie view of the two-force member: through pivot and contact, and the slider does work c_i."""
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(22)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        jac = wrench_jacobian(robot, pose, sliders)
        for i in range(4):
            twists = lie.chain_body_jacobian(lie.chain_model(robot, pose, sliders, i))  # l1, theta2, l3, gamma
            power = jac.matrix[:, i] @ twists
            assert abs(power[1]) < 1e-12 and abs(power[3]) < 1e-12
            assert power[0] == pytest.approx(jac.geometry.rail_projection[i], abs=1e-12)
            assert power[2] == pytest.approx(-1.0, abs=1e-12)  # lengthening the cable works against T


def test_slider_equilibrium_rows_match_a_force_balance_of_the_carriage():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(23)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        jac = wrench_jacobian(robot, pose, sliders)
        assert jac.equality_names == ('active:slider1', 'active:slider2', 'active:slider3', 'active:slider4')
        assert np.allclose(jac.equality_mass, robot.slider_mass)
        u, d, _ = first_principles(robot, pose, sliders)
        tensions = rng.uniform(robot.tension_min, robot.tension_max)
        accel = rng.normal(size=4)
        # Carriage j: m a = F_j + (cable pull on the carriage, -T u) . d  =>  F_j = T (u . d) + m a.
        forces = tensions * np.sum(u * d, axis=1) + robot.slider_mass * accel
        x = np.concatenate([tensions, forces])
        assert np.allclose(jac.equality_matrix @ x, jac.equality_rhs(accel), atol=1e-12)
        x[5] += 1e-3
        assert not np.allclose(jac.equality_matrix @ x, jac.equality_rhs(accel), atol=1e-6)
    assert np.array_equal(jac.equality_rhs(None), np.zeros(4))


def test_equality_rows_by_status():
    robot = load_robot('paper_4prpr').with_slider_status(['active', 'passive', 'locked', 'active'])
    pose = np.array([0.02, -0.04, 0.1])
    jac = wrench_jacobian(robot, pose)
    assert jac.columns == ('cable1', 'cable2', 'cable3', 'cable4', 'slider1', 'slider4')
    assert jac.equality_names == ('active:slider1', 'passive:slider2', 'active:slider4')
    assert jac.equality_sliders.tolist() == [0, 1, 3]
    assert np.allclose(jac.equality_mass, [0.05, 0.0, 0.05])
    c = jac.geometry.rail_projection
    expected = np.zeros((3, 6))
    expected[0, [0, 4]] = [-c[0], 1.0]
    expected[1, 1] = c[1]           # passive: c T = 0
    expected[2, [3, 5]] = [-c[3], 1.0]
    assert np.allclose(jac.equality_matrix, expected)
    assert np.allclose(jac.lower, [0, 0, 0, 0, -0.1, -0.1]) and np.allclose(jac.upper, [1, 1, 1, 1, 0.1, 0.1])
    d = jac.as_dict()
    assert d['columns'][-1] == 'slider4' and len(d['equality_matrix']) == 3


def test_effective_tension_bounds_are_exactly_the_slider_limits():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(24)
    for _ in range(20):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        accel = rng.normal(scale=3.0, size=4)
        g = wrench_jacobian(robot, pose, sliders).geometry
        lo, hi = effective_tension_bounds(robot, g, accel)
        c = g.rail_projection
        force = lambda t: c * t + robot.slider_mass * accel  # noqa: E731
        if np.any(lo > hi):
            continue
        inside = lo + rng.uniform(size=(50, 4)) * (hi - lo)
        f = force(inside)
        assert np.all(f >= robot.slider_force_min - 1e-9) and np.all(f <= robot.slider_force_max + 1e-9)
        assert np.all(inside >= robot.tension_min) and np.all(inside <= robot.tension_max)
        # Just beyond a bound that a slider (not the tension limit) sets, its force leaves its limits.
        for i in range(4):
            for bound, step, tlimit in ((hi[i], 1e-6, robot.tension_max[i]), (lo[i], -1e-6, robot.tension_min[i])):
                if abs(bound - tlimit) > 1e-9:
                    f = force(np.where(np.arange(4) == i, bound + step, lo))[i]
                    assert f > robot.slider_force_max[i] or f < robot.slider_force_min[i]


def test_passive_and_locked_sliders_in_effective_bounds():
    robot = load_robot('paper_4prpr').with_slider_status(['passive', 'locked', 'active', 'active'])
    g = wrench_jacobian(robot, [0.0, 0.0, 0.0]).geometry
    lo, hi = effective_tension_bounds(robot, g)
    assert lo[0] == hi[0] == 0.0              # passive, cable not perpendicular to the rail: no tension
    assert (lo[1], hi[1]) == (0.0, 1.0)       # locked: the brake takes any rail load
    assert hi[2] == pytest.approx(0.1 / abs(g.rail_projection[2]))
    # A cable perpendicular to a passive slider's rail may pull freely.
    pose = [0.5 - 0.195, 0.0, 0.0]  # attachment 1 right below exit point 1
    g = wrench_jacobian(robot, pose).geometry
    assert abs(g.rail_projection[0]) < 1e-12
    lo, hi = effective_tension_bounds(robot, g)
    assert (lo[0], hi[0]) == (0.0, 1.0)


# ----- paper -------------------------------------------------------------------------------------------

def test_paper_and_statics_agree_on_case_2():
    robot = load_robot('paper_4rpr')
    assert paper_case(robot) == 'case2'
    rng = np.random.default_rng(25)
    for _ in range(20):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        for frame in ('platform', 'world'):
            paper = wrench_jacobian(robot, pose, sliders, formulation='paper', frame=frame)
            statics = wrench_jacobian(robot, pose, sliders, formulation='statics', frame=frame)
            assert paper.columns == statics.columns == robot.cable_names
            assert np.allclose(paper.matrix, statics.matrix, rtol=0, atol=1e-14)
            assert paper.equality_matrix.shape == (0, 4) and statics.equality_matrix.shape == (0, 4)


def test_paper_columns_are_the_printed_snrws_moved_to_the_platform():
    """Case 3: w_l1^f = (0, -1, l3), w_l3^f = (-sin t2, -cos t2, l3 cos t2) in {F}, moved to {O} by Ad^T,
    and each is reciprocal to exactly the joints the paper names."""
    robot = load_robot('paper_4prpr')
    assert paper_case(robot) == 'case3'
    rng = np.random.default_rng(26)
    for _ in range(10):
        pose, sliders = random_configuration(robot, rng, phi=0.35)
        mat = paper_wrench_matrix(robot, pose, sliders)
        assert mat.shape == (3, 8)
        for i in range(4):
            model = lie.chain_model(robot, pose, sliders, i)
            l1, t2, l3, gamma = model.q
            frames = lie.chain_frames(model)
            g_fo = lie.se2_inverse(frames[3]) @ frames[4]
            ad_t = lie.adjoint(g_fo).T
            w_l1 = ad_t @ np.array([0.0, -1.0, l3])
            w_l3 = ad_t @ np.array([-np.sin(t2), -np.cos(t2), l3 * np.cos(t2)])
            assert np.allclose(mat[:, 4 + i], w_l1, atol=1e-13)
            sign = np.sign(mat[:, i] @ w_l3)
            assert np.allclose(mat[:, i], sign * w_l3, atol=1e-13)
            # The printed closed forms in {O}.
            x, y = model.contact
            assert np.allclose(w_l1, [-np.sin(gamma), -np.cos(gamma), l3 - x * np.cos(gamma) + y * np.sin(gamma)])
            twists = lie.chain_body_jacobian(model)  # columns l1, theta2, l3, gamma
            assert np.allclose(w_l1 @ twists[:, [1, 2]], 0.0, atol=1e-12)   # [t_theta2 t_l3]^T w_l1 = 0
            assert np.allclose(w_l3 @ twists[:, [0, 1]], 0.0, atol=1e-12)   # [t_theta2 t_l1]^T w_l3 = 0
            assert abs(w_l1 @ twists[:, 3]) > 1e-6  # ...but not to the contact revolute
            # "Positive tensions": the cable column pulls along the cable.
            u_body = lie.se2_inverse(lie.se2(0, 0, pose[2]))[:2, :2] @ wrench_matrix(robot, pose, sliders,
                                                                                     frame='world')[:2, i]
            assert mat[:2, i] @ u_body >= 0


def test_paper_case_4_assembles_chains_by_their_own_status():
    case4 = load_robot('paper_3rpr_1prpr')
    case3 = load_robot('paper_4prpr')
    case2 = load_robot('paper_4rpr')
    assert paper_case(case4) == 'case4'
    rng = np.random.default_rng(27)
    for _ in range(5):
        pose, sliders = random_configuration(case4, rng, phi=0.35)
        m4 = paper_wrench_matrix(case4, pose, sliders)
        m3 = paper_wrench_matrix(case3, pose, sliders)
        m2 = paper_wrench_matrix(case2, pose, sliders)
        assert m4.shape == (3, 5)  # "a wrench Jacobian of size 3 by 5"
        assert np.allclose(m4[:, 0], m3[:, 0]) and np.allclose(m4[:, 4], m3[:, 4])  # active chain: Case 3
        assert np.allclose(m4[:, 1:4], m2[:, 1:4])  # locked chains: Case 2


def test_cases_3_and_4_differ_between_formulations():
    """The paper's Case-3 AWS is ~850x the physically available one, and claims wrenches no tension can make."""
    robot = load_robot('paper_4prpr')
    home = [0.0, 0.0, 0.0]
    paper_volume = available_wrench_set(robot, home, formulation='paper').volume
    statics_volume = available_wrench_set(robot, home, formulation='statics').volume
    cables_volume = available_wrench_set(load_robot('paper_4rpr'), home).volume  # any slider force allowed
    assert paper_volume == pytest.approx(3.5072543, rel=1e-6)
    assert statics_volume == pytest.approx(0.0041537221, rel=1e-6)
    assert cables_volume == pytest.approx(0.84271383, rel=1e-6)
    assert statics_volume < cables_volume < paper_volume
    # A pure moment of 1 N m: inside the paper's AWS ...
    wrench = np.array([0.0, 0.0, 1.0])
    paper = wrench_jacobian(robot, home, formulation='paper')
    assert feasible(paper.matrix, paper.lower, paper.upper, wrench)
    # ... but no tension set T in [0, 1] produces it, with the slider limits (statics LP) ...
    statics = wrench_jacobian(robot, home, formulation='statics')
    assert not feasible(statics.matrix, statics.lower, statics.upper, wrench,
                        statics.equality_matrix, np.zeros(4))
    # ... or even with unbounded slider forces: the cables alone cannot make it.
    assert not feasible(statics.matrix[:, :4], statics.lower[:4], statics.upper[:4], wrench)
    assert feasible(statics.matrix[:, :4], statics.lower[:4], statics.upper[:4], 0.2 * wrench)
    # Case 4: the same over-claim with one active slider.
    case4 = load_robot('paper_3rpr_1prpr')
    assert available_wrench_set(case4, home, formulation='paper').volume == pytest.approx(1.9494909, rel=1e-6)
    assert available_wrench_set(case4, home, formulation='statics').volume == pytest.approx(0.31824086, rel=1e-6)
    paper4 = wrench_jacobian(case4, home, formulation='paper')
    statics4 = wrench_jacobian(case4, home, formulation='statics')
    assert feasible(paper4.matrix, paper4.lower, paper4.upper, 0.5 * wrench)
    assert not feasible(statics4.matrix, statics4.lower, statics4.upper, 0.5 * wrench,
                        statics4.equality_matrix, np.zeros(1))
    assert not feasible(statics4.matrix[:, :4], statics4.lower[:4], statics4.upper[:4], 0.5 * wrench)


def test_paper_world_frame_rotates_forces():
    robot = load_robot('paper_3rpr_1prpr')
    pose = np.array([0.03, 0.02, 0.3])
    platform = wrench_jacobian(robot, pose, formulation='paper', frame='platform').matrix
    world = wrench_jacobian(robot, pose, formulation='paper', frame='world').matrix
    c, s = np.cos(pose[2]), np.sin(pose[2])
    assert np.allclose(world[:2], np.array([[c, -s], [s, c]]) @ platform[:2])
    assert np.allclose(world[2], platform[2])


def test_bad_choices_and_batches_are_rejected():
    robot = load_robot('paper_4rpr')
    with pytest.raises(InputError, match="formulation: 'exact' is not one of"):
        wrench_jacobian(robot, [0, 0, 0], formulation='exact')
    with pytest.raises(InputError, match="frame: 'body' is not one of"):
        wrench_jacobian(robot, [0, 0, 0], frame='body')
    with pytest.raises(InputError, match='one pose'):
        wrench_jacobian(robot, np.zeros((2, 3)))
    with pytest.raises(InputError, match='pose: not numeric'):
        paper_wrench_matrix(robot, 'abc')
    with pytest.raises(InputError, match='pose: contains non-finite'):
        wrench_matrix(robot, [0.0, 0.0, np.nan])
    lab = load_robot('lab_4prpr')
    geometry = wrench_jacobian(lab, [0, 0, 0]).geometry
    for accel, what in (([np.nan] * 4, 'non-finite'), ([0.0] * 3, 'expected shape'), ('fast', 'not numeric')):
        with pytest.raises(InputError, match=f'slider_accel: .*{what}'):
            effective_tension_bounds(lab, geometry, accel)
    with pytest.raises(InputError, match='slider_accel: shape'):
        effective_tension_bounds(lab, wrench_jacobian(lab, [0, 0, 0]).geometry, np.zeros((2, 4)))
    jac = wrench_jacobian(lab, [0, 0, 0])
    with pytest.raises(InputError, match='slider_accel: expected one finite acceleration per slider'):
        jac.equality_rhs([1.0, 2.0])
    assert np.allclose(jac.equality_rhs([1.0, 2.0, 3.0, 4.0]), lab.slider_mass * [1.0, 2.0, 3.0, 4.0])
    batch = wrench_matrix(robot, np.zeros((5, 3)))
    assert batch.shape == (5, 3, 4)
    assert paper_wrench_matrix(load_robot('paper_4prpr'), np.zeros((2, 3))).shape == (2, 3, 8)
