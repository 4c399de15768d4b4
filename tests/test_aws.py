"""Available wrench set: the paper's AWS claims, capacity margin (hyperplane shifting vs qhull), closure."""
import threading
from itertools import product

import numpy as np
import pytest
from scipy.optimize import brentq, linprog

from rcdpr_ros.core import aws
from rcdpr_ros.core.errors import GeometryError, InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import effective_tension_bounds, wrench_jacobian, wrench_matrix

from problems import random_configuration

HOME = np.zeros(3)


def random_required(rng, scale, center=np.zeros(3)):
    """A required point or box around ``center``, sometimes far enough out to be infeasible."""
    if rng.uniform() < 0.3:
        return center + rng.normal(scale=scale, size=3)
    lo = center + rng.normal(scale=scale, size=3)
    return aws.RequiredWrenchSet.box(lo, lo + rng.uniform(0, 0.5 * scale, 3))


def same_point_sets(a, b, tol=1e-12):
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return a.shape == b.shape and d.min(axis=1).max() < tol and d.min(axis=0).max() < tol


# ----- the paper's 4-RPR claims (section 4.1) ---------------------------------------------------------

@pytest.mark.parametrize('formulation', ['statics', 'paper'])
def test_4rpr_polytope_at_phi_0(formulation):
    robot = load_robot('paper_4rpr')
    poly = aws.available_wrench_set(robot, HOME, formulation=formulation)
    assert poly.n_images == 16                       # "16 combinations"
    assert poly.n_hull_vertices == 14                # "14 external vertices"
    assert poly.n_internal_vertices == 2             # "two internal vertices which are coincident"
    assert poly.internal_points.shape == (1, 3)
    assert np.allclose(poly.internal_points[0], 0.0, atol=1e-15)
    # The two are all-minimum and all-maximum tensions ("fighting against each other or zero").
    assert sorted(poly.internal_combinations[0]) == [0, 15]
    assert A_facets(poly) == 12
    assert poly.volume == pytest.approx(0.84271383, rel=1e-7)
    # "Symmetric along all three axes": every sign flip maps the vertex set onto itself, including
    # the mirror (fx, fy, mz) -> (-fx, fy, -mz) and the central symmetry.
    for signs in product([1.0, -1.0], repeat=3):
        assert same_point_sets(poly.vertices * np.array(signs), poly.vertices), signs
    assert np.allclose(poly.centroid(), 0.0, atol=1e-15)
    # H- and V-representations agree.
    assert np.all(poly.vertices @ poly.A.T <= poly.b + 1e-12)
    assert np.all(poly.contains(poly.images))


def A_facets(poly):
    return int(poly.A.shape[0])


def test_4rpr_aws_shifts_with_orientation():
    """phi = -0.35 moves the AWS towards +mz, +0.35 towards -mz (centroid), symmetric margins."""
    robot = load_robot('paper_4rpr')
    minus = aws.available_wrench_set(robot, [0.0, 0.0, -0.35])
    plus = aws.available_wrench_set(robot, [0.0, 0.0, 0.35])
    assert minus.centroid()[2] == pytest.approx(0.16348234, rel=1e-7)
    assert plus.centroid()[2] == pytest.approx(-0.16348234, rel=1e-7)
    assert np.allclose(minus.centroid()[:2], 0.0, atol=1e-14)
    assert minus.volume == pytest.approx(plus.volume, rel=1e-12)
    # Less moment in the same direction as the rotation: max mz shrinks at +0.35, min mz at -0.35.
    zero = aws.available_wrench_set(robot, HOME)
    assert plus.vertices[:, 2].max() < 0.15 * zero.vertices[:, 2].max()
    assert minus.vertices[:, 2].min() > 0.15 * zero.vertices[:, 2].min()
    margins = aws.robot_capacity_margin(robot, np.array([[0, 0, -0.35], [0, 0, 0], [0, 0, 0.35]]))
    assert margins[0] == pytest.approx(margins[2], rel=1e-12)
    assert margins[1] == pytest.approx(0.21771840, rel=1e-7)
    assert margins[0] == pytest.approx(0.02716852, rel=1e-6)


def null_space_closure_boundary(robot):
    """Independent closure edge for phi > 0: the cofactor null vector of the 3x4 matrix changes sign."""
    def null_vector(phi):
        w = wrench_matrix(robot, [0.0, 0.0, phi])
        return np.array([(-1) ** k * np.linalg.det(np.delete(w, k, axis=1)) for k in range(4)])

    def least_component(phi):  # > 0 iff all tensions of the 1-D null space share a sign
        n = null_vector(phi)
        return np.min(n * np.sign(n.sum()))

    return brentq(least_component, 0.0, 0.6, xtol=1e-14), brentq(least_component, -0.6, 0.0, xtol=1e-14)


def test_4rpr_closure_interval_against_the_null_space():
    robot = load_robot('paper_4rpr')
    upper, lower = null_space_closure_boundary(robot)
    assert upper == pytest.approx(0.3960814416, abs=1e-9)
    assert lower == pytest.approx(-upper, abs=1e-12)
    intervals = aws.closure_intervals(robot, [0.0, 0.0])
    assert len(intervals) == 1
    assert intervals[0][0] == pytest.approx(lower, abs=2e-7)
    assert intervals[0][1] == pytest.approx(upper, abs=2e-7)
    # "Near phi = +-0.4" closure is lost.
    closure = aws.robot_wrench_closure(robot, np.array([[0, 0, p] for p in (-0.41, -0.39, 0.0, 0.39, 0.41)]))
    assert closure.tolist() == [False, True, True, True, False]
    # At 0.4 the zero wrench is a vertex: margin ~ 0 (the polytope becomes a cuboid-like set on mz = 0).
    assert abs(float(aws.robot_capacity_margin(robot, [0.0, 0.0, 0.4]))) < 1e-12


# ----- Cases 3 and 4 --------------------------------------------------------------------------------

def test_case_3_and_4_image_counts_and_the_papers_16_vs_32():
    case3 = aws.available_wrench_set(load_robot('paper_4prpr'), HOME, formulation='paper')
    assert case3.n_images == 2 ** 8 == 256                 # "2^8 = 256 vertices"
    assert case3.n_hull_vertices == 32 and case3.n_internal_vertices == 224
    case4 = aws.available_wrench_set(load_robot('paper_3rpr_1prpr'), HOME, formulation='paper')
    # The paper writes "16 (2^5)" vertices for Case 4: 2^5 is 32, which is what the 3 x 5 matrix gives.
    assert case4.n_images == 2 ** 5 == 32
    assert case4.n_hull_vertices == 22 and case4.n_internal_vertices == 10
    # Statics: the sliders add no generator, so 2^4 images whatever their status.
    assert aws.available_wrench_set(load_robot('paper_3rpr_1prpr'), HOME).n_images == 16


def test_case_4_orientation_asymmetry():
    """Section 4.2: with one mobile base the AWS at phi = +0.4 is far larger than at -0.4 (paper model)."""
    robot = load_robot('paper_3rpr_1prpr')
    poses = np.array([[0, 0, -0.4], [0, 0, 0.4]])
    paper = aws.robot_capacity_margin(robot, poses, formulation='paper')
    assert paper[1] > 4 * paper[0] > 0
    assert paper == pytest.approx([0.062129, 0.294010], abs=2e-6)
    # Not reproduced: the paper sees the lowest vertex "just above mz = 0" at -0.4; the slider column
    # w_l1 reaches below it.
    low = aws.available_wrench_set(robot, poses[0], formulation='paper').vertices[:, 2].min()
    assert low == pytest.approx(-0.0683, abs=1e-4)
    # Physically (statics) the slider cannot add a moment: closure is lost at both +-0.4, as for 4-RPR.
    statics = aws.robot_capacity_margin(robot, poses)
    assert np.all(np.abs(statics) < 1e-12)
    assert not aws.robot_wrench_closure(robot, poses).any()
    intervals = aws.closure_intervals(robot, [0.0, 0.0])
    assert len(intervals) == 1 and intervals[0] == pytest.approx([-0.3960814, 0.3960814], abs=2e-7)
    # The paper model with its bidirectional slider column keeps closure over every orientation.
    assert aws.closure_intervals(robot, [0.0, 0.0], formulation='paper') == [[-np.pi / 2, np.pi / 2]]


# ----- capacity margin: hyperplane shifting vs hull --------------------------------------------------

@pytest.mark.parametrize('m', [4, 5, 8])
def test_hyperplane_shifting_equals_the_hull_distance(m):
    rng = np.random.default_rng(30 + m)
    signs = []
    for _ in range(40):
        w = rng.normal(size=(3, m))
        lo = np.where(rng.uniform(size=m) < 0.3, -rng.uniform(0.1, 1, m), rng.uniform(0, 0.3, m))
        hi = lo + rng.uniform(0.05, 1.0, m)
        poly = aws.polytope(w, lo, hi)
        size = np.abs(w @ np.diag(hi - lo)).sum(axis=1).min()
        req = random_required(rng, 0.3 * size, poly.centroid())
        assert not poly.degenerate
        expected = poly.capacity_margin(req)
        got = float(aws.capacity_margin(w, lo, hi, req))
        assert got == pytest.approx(expected, rel=1e-10, abs=1e-12)
        signs.append(np.sign(expected))
        if isinstance(req, np.ndarray):
            assert bool(poly.contains(req, tol=1e-12)) == (got >= -1e-12)
    assert signs.count(-1) >= 8 and signs.count(1) >= 8  # both feasible and infeasible cases


@pytest.mark.parametrize('name,formulation', [('paper_4rpr', 'statics'), ('paper_4prpr', 'statics'),
                                              ('paper_4prpr', 'paper'), ('paper_3rpr_1prpr', 'paper'),
                                              ('lab_4prpr', 'statics')])
def test_robot_margins_equal_the_hull_distance(name, formulation):
    robot = load_robot(name)
    rng = np.random.default_rng(40)
    configs = [random_configuration(robot, rng, phi=0.35) for _ in range(12)]
    poses = np.array([p for p, _ in configs])
    sliders = np.array([s for _, s in configs])
    scale = 0.3 * float(np.max(robot.tension_max))
    for req in (None, random_required(rng, scale)):
        batch = aws.robot_capacity_margin(robot, poses, sliders, formulation, req)
        for k, (pose, s) in enumerate(configs):
            poly = aws.available_wrench_set(robot, pose, s, formulation)
            if poly.empty:
                assert batch[k] == -np.inf
            else:
                assert batch[k] == pytest.approx(poly.capacity_margin(req), rel=1e-9, abs=1e-12)


def test_batched_equals_looped_across_chunks_and_shapes():
    rng = np.random.default_rng(50)
    for m in (4, 8):
        w = rng.normal(size=(3, 250, 3, m))
        lo = rng.uniform(-0.5, 0.2, size=(3, 250, m))
        hi = lo + rng.uniform(0.0, 1.0, size=(3, 250, m))
        hi[0, :5] = lo[0, :5] - 0.1  # some empty sets
        req = aws.RequiredWrenchSet([0.1, -0.1, 0.05], [0.05, 0.02, 0.01])
        batch = aws.capacity_margin(w, lo, hi, req, chunk=64)
        assert batch.shape == (3, 250)
        looped = np.array([[float(aws.capacity_margin(w[a, b], lo[a, b], hi[a, b], req)) for b in range(250)]
                           for a in range(3)])
        assert np.array_equal(np.isinf(batch), np.isinf(looped))
        finite = np.isfinite(looped)
        assert np.allclose(batch[finite], looped[finite], rtol=1e-12, atol=1e-14)
        assert np.all(batch[0, :5] == -np.inf)
        # Shared bounds (m,) give the same as per-configuration bounds.
        shared = aws.capacity_margin(w, lo[0, 7], hi[0, 7], req, chunk=100)
        assert np.allclose(shared, aws.capacity_margin(w, np.broadcast_to(lo[0, 7], lo.shape),
                                                       np.broadcast_to(hi[0, 7], hi.shape), req), atol=1e-14)


def test_empty_and_degenerate_sets():
    rng = np.random.default_rng(60)
    w = rng.normal(size=(3, 4))
    assert aws.capacity_margin(w, [0, 0, 1, 0], [1, 1, 0.5, 1]) == -np.inf          # lo > hi
    assert aws.capacity_margin(w, [0, 0, np.inf, 0], [1, 1, -np.inf, 1]) == -np.inf  # as effective bounds give
    assert aws.capacity_margin(np.outer([1.0, 2.0, 0.5], [1, -1, 2, 0.3]), np.zeros(4), np.ones(4)) == -np.inf
    assert aws.capacity_margin(w, np.zeros(4), np.zeros(4)) == -np.inf               # a single point
    assert aws.capacity_margin(w[:, :1], [0.0], [1.0]) == -np.inf                     # one generator
    # A passive slider whose cable must stay taut (T_min > 0) cannot hold: empty AWS.
    lab = load_robot('lab_4prpr').with_slider_status({'slider2': 'passive'})
    assert aws.robot_capacity_margin(lab, HOME) == -np.inf
    assert aws.available_wrench_set(lab, HOME).empty
    assert aws.aws_summary(lab, HOME).feasible is False
    # A cable perpendicular to its active slider's rail while the slider must accelerate beyond its
    # force limit: no tension helps, the effective interval is [inf, -inf].
    lab = load_robot('lab_4prpr')
    pose, accel = [0.95 - 0.2, 0.0, 0.0], [100.0, 0.0, 0.0, 0.0]
    lo, hi = effective_tension_bounds(lab, wrench_jacobian(lab, pose).geometry, accel)
    assert (lo[0], hi[0]) == (np.inf, -np.inf)
    poly = aws.available_wrench_set(lab, pose, slider_accel=accel)
    assert poly.empty and poly.n_images == 0 and poly.capacity_margin() == -np.inf
    assert not poly.contains([0.0, 0.0, 0.0])
    with pytest.raises(GeometryError, match='empty'):
        poly.centroid()
    summary = aws.aws_summary(lab, pose, slider_accel=accel)
    assert summary.capacity_margin == -np.inf and not summary.feasible and not summary.wrench_closure


def test_zero_range_generators_span_no_facet():
    rng = np.random.default_rng(61)
    for _ in range(30):
        w = rng.normal(size=(3, 5))
        lo, hi = np.zeros(5), np.ones(5)
        lo[2] = hi[2] = rng.uniform(-1, 1)  # fixed actuator: only shifts the set
        req = rng.normal(scale=2.0, size=3)
        poly = aws.polytope(w, lo, hi)
        assert float(aws.capacity_margin(w, lo, hi, req)) == pytest.approx(poly.capacity_margin(req), abs=1e-12)
    # A robot case: a passive slider whose cable may be slack (T in [0, 0]).
    robot = load_robot('paper_4prpr').with_slider_status({'slider1': 'passive'})
    poses = np.array([[0.05, -0.02, 0.1], [-0.1, 0.05, -0.2]])
    for pose, margin in zip(poses, aws.robot_capacity_margin(robot, poses, required=[0.01, 0.02, 0.0])):
        assert margin == pytest.approx(aws.available_wrench_set(robot, pose).capacity_margin([0.01, 0.02, 0.0]),
                                       abs=1e-12)


def test_flat_aws_margin_is_the_in_plane_distance():
    """A rank-2 AWS: margin 0 inside it, -(distance to its nearest edge line) outside, off-plane < 0."""
    rng = np.random.default_rng(62)
    basis = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    e1, e2, normal = basis.T
    gen2d = rng.normal(size=(2, 4))
    w = np.outer(e1, gen2d[0]) + np.outer(e2, gen2d[1])
    lo, hi = np.zeros(4), np.ones(4)
    assert aws.polytope(w, lo, hi).degenerate
    centre2d = gen2d @ (0.5 * (lo + hi))
    for _ in range(20):
        p2 = centre2d + rng.normal(scale=2.0, size=2)
        point = e1 * p2[0] + e2 * p2[1]
        # Independent 2-D zonogon margin: edge normals perpendicular to each generator.
        s = []
        for k in range(4):
            n = np.array([-gen2d[1, k], gen2d[0, k]]) / np.hypot(*gen2d[:, k])
            s.append(0.5 * np.sum(np.abs(n @ gen2d)) - abs(n @ (centre2d - p2)))
        expected = min(min(s), 0.0)
        assert float(aws.capacity_margin(w, lo, hi, point)) == pytest.approx(expected, abs=1e-12)
        assert bool(aws.polytope(w, lo, hi).contains(point)) == (min(s) >= 0)
        assert float(aws.capacity_margin(w, lo, hi, point + 0.3 * normal)) <= -0.3 + 1e-12


def test_statics_aws_is_the_set_reachable_within_slider_limits():
    robot = load_robot('paper_4prpr')
    rng = np.random.default_rng(70)
    pose, sliders = np.array([0.07, -0.04, 0.12]), np.array([0.3, -0.45, -0.35, 0.4])
    jac = wrench_jacobian(robot, pose, sliders)
    lo, hi = effective_tension_bounds(robot, jac.geometry)
    c = jac.geometry.rail_projection
    poly = aws.available_wrench_set(robot, pose, sliders)
    # Random tensions in the effective bounds: slider forces within limits and the wrench in the AWS.
    tensions = lo + rng.uniform(size=(500, 4)) * (hi - lo)
    forces = tensions * c
    assert np.all(np.abs(forces) <= 0.1 + 1e-12)
    wrenches = tensions @ jac.matrix[:, :4].T
    assert np.all(poly.contains(wrenches, tol=1e-12))

    def lp(target, force_bound):
        a_eq = np.vstack([jac.matrix, jac.equality_matrix])
        b_eq = np.concatenate([target, np.zeros(4)])
        bounds = [(0.0, 1.0)] * 4 + [(-force_bound, force_bound)] * 4
        return linprog(np.zeros(8), A_eq=a_eq, b_eq=b_eq, bounds=bounds, method='highs')

    # Just outside the AWS, beyond a hull vertex (radially from the centre): no tension set within
    # the slider limits produces it, but the cables alone could, with a slider force beyond its limit.
    found = 0
    for vertex in poly.vertices:
        radial = (vertex - poly.centroid()) / np.linalg.norm(vertex - poly.centroid())
        outside = vertex + 1e-4 * radial
        assert float(aws.robot_capacity_margin(robot, pose, sliders, required=outside)) < 0
        assert lp(outside, 0.1).status == 2         # infeasible with the slider limits
        assert lp(vertex, 0.1).status == 0          # the vertex itself is reachable
        relaxed = lp(outside, np.inf)
        if relaxed.status == 0:
            assert np.max(np.abs(relaxed.x[4:])) > 0.1
            found += 1
    assert found >= 4


# ----- summaries, polytope helpers, closure semantics -----------------------------------------------

def test_aws_summary_and_polytope_helpers():
    robot = load_robot('paper_3rpr_1prpr')
    pose = [0.02, -0.03, 0.1]
    for formulation in ('statics', 'paper'):
        summary = aws.aws_summary(robot, pose, formulation=formulation)
        poly = aws.available_wrench_set(robot, pose, formulation=formulation)
        d = summary.as_dict()
        assert d['formulation'] == formulation
        assert d['images'] == poly.n_images and d['hull_vertices'] == poly.n_hull_vertices
        assert d['internal_vertices'] == poly.n_internal_vertices and d['facets'] == poly.A.shape[0]
        assert d['capacity_margin'] == pytest.approx(poly.capacity_margin(), abs=1e-12)
        assert d['volume'] == poly.volume and d['feasible'] is True and d['wrench_closure'] is True
    poly = aws.available_wrench_set(robot, pose, formulation='paper')
    top = poly.with_actuator_fixed('cable1', 'max')
    bottom = poly.with_actuator_fixed(0, 'min')
    assert top.volume < poly.volume and bottom.volume < poly.volume
    assert np.all(poly.contains(top.vertices, tol=1e-12)) and np.all(poly.contains(bottom.vertices, tol=1e-12))
    assert np.allclose(top.vertices.mean(axis=0) - bottom.vertices.mean(axis=0), poly.generators[:, 0], atol=1e-12)
    summary = poly.summary()
    assert summary['images'] == 32 and summary['empty'] is False


def test_wrench_closure_ignores_magnitudes_but_not_signs():
    w = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0], [1.0, 1.0, 1.0, -3.0]])
    # A positive null vector (1, 1, 1, 1) exists: closure with cables.
    assert aws.wrench_closure(w, np.zeros(4), np.full(4, 1e-3))
    assert aws.wrench_closure(w, np.full(4, 0.5), np.full(4, 100.0))
    # Flip one column: no positive null vector, and cables cannot push.
    assert not aws.wrench_closure(w * [1, 1, 1, -1], np.zeros(4), np.ones(4))
    # ... but a bidirectional actuator restores it.
    assert aws.wrench_closure(w * [1, 1, 1, -1], [0, 0, 0, -1], np.ones(4))


def test_margins_are_thread_safe():
    rng = np.random.default_rng(80)
    w = rng.normal(size=(6000, 3, 5))
    lo, hi = np.zeros(5), np.ones(5)
    expected = aws.capacity_margin(w, lo, hi)
    results = [None] * 4

    def work(k):
        results[k] = aws.capacity_margin(w, lo, hi)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        assert np.array_equal(r, expected)


def test_input_errors():
    w = np.ones((3, 4))
    with pytest.raises(InputError, match=r'wrench_matrices: expected shape \(\.\.\., 3, m\)'):
        aws.capacity_margin(np.ones((2, 4)), np.zeros(4), np.ones(4))
    with pytest.raises(InputError, match='wrench_matrices: contains non-finite values'):
        aws.capacity_margin(np.full((3, 4), np.nan), np.zeros(4), np.ones(4))
    with pytest.raises(InputError, match='lower/upper: non-finite'):
        aws.capacity_margin(w, [0, 0, 0, -np.inf], np.ones(4))
    with pytest.raises(InputError, match='lower/upper: shapes'):
        aws.capacity_margin(w, np.zeros(3), np.ones(3))
    with pytest.raises(InputError, match='required'):
        aws.capacity_margin(w, np.zeros(4), np.ones(4), required=[1.0, 2.0])
    with pytest.raises(InputError, match=r'required: lower \[1.0, 0.0, 0.0\] > upper'):
        aws.RequiredWrenchSet.box([1, 0, 0], [0, 1, 1])
    with pytest.raises(InputError, match='half_widths: must be >= 0'):
        aws.RequiredWrenchSet([0, 0, 0], [-1, 0, 0])
    with pytest.raises(InputError, match='required: not numeric'):
        aws.capacity_margin(w, np.zeros(4), np.ones(4), required='abc')
    with pytest.raises(InputError, match='slider_accel'):
        aws.robot_capacity_margin(load_robot('lab_4prpr'), HOME, slider_accel=[0.0] * 3)
    with pytest.raises(InputError, match='slider_accel'):
        aws.aws_generators(load_robot('lab_4prpr'), HOME, slider_accel=[np.nan] * 4)
    with pytest.raises(InputError, match="formulation: 'x' is not one of"):
        aws.aws_generators(load_robot('paper_4rpr'), HOME, formulation='x')
    with pytest.raises(InputError, match='one pose'):
        aws.available_wrench_set(load_robot('paper_4rpr'), np.zeros((2, 3)))
