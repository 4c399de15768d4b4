"""Wrench and AWS checks fed partly bad input next to all-bad input (an ``.all`` <-> ``.any`` swap in a
validity check passes tests that only ever use fully bad or fully good arrays), and batches that mix
good and bad configurations."""
import numpy as np
import pytest

from rcdpr_ros.core.aws import (RequiredWrenchSet, capacity_margin, closure_bounds, feasibility_threshold,
                                is_zero_wrench, polytope, robot_capacity_margin, wrench_closure)
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import check_drivable_slider_accel, slider_accelerations, wrench_jacobian

CUBE_W = np.eye(3)


def test_one_negative_half_width_is_refused():
    for h in ([0.1, -0.1, 0.2], [-1.0, -1.0, -1.0]):
        with pytest.raises(InputError, match='required.half_widths: must be >= 0'):
            RequiredWrenchSet(np.zeros(3), np.array(h))
    assert RequiredWrenchSet(np.zeros(3), np.array([0.0, 0.1, 0.2])).half_widths[2] == 0.2


def test_one_inverted_box_side_is_refused():
    for lo in ([0.0, 2.0, 0.0], [2.0, 2.0, 2.0]):
        with pytest.raises(InputError, match='required: lower'):
            RequiredWrenchSet.box(lo, [1.0, 1.0, 1.0])


def test_a_batch_with_one_empty_interval_gives_minus_inf_only_there():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(5, 3, 6))
    lo = np.zeros((5, 6))
    hi = np.ones((5, 6))
    lo[2, 4], hi[2, 4] = 1.0, 0.5                          # configuration 2: one empty interval
    margins = capacity_margin(w, lo, hi)
    assert margins[2] == -np.inf
    for k in (0, 1, 3, 4):
        assert np.isfinite(margins[k])
        assert margins[k] == pytest.approx(float(capacity_margin(w[k], lo[k], hi[k])), abs=1e-12)
    closed = wrench_closure(w, lo, hi)
    assert not closed[2]
    assert closed.tolist() == [bool(wrench_closure(w[k], lo[k], hi[k])) for k in range(5)]


def test_shared_bounds_with_one_inverted_entry_empty_every_configuration():
    rng = np.random.default_rng(4)
    w = rng.normal(size=(4, 3, 5))
    lo, hi = np.zeros(5), np.ones(5)
    assert np.all(np.isfinite(capacity_margin(w, lo, hi)))
    lo[1] = 2.0
    assert np.all(capacity_margin(w, lo, hi) == -np.inf)


def test_one_non_finite_generator_entry_is_refused():
    w = np.tile(np.eye(3)[None], (3, 1, 1))
    w[1, 2, 0] = np.nan
    with pytest.raises(InputError, match='wrench_matrices: contains non-finite'):
        capacity_margin(w, -np.ones(3), np.ones(3))


def test_one_non_finite_bound_of_a_non_empty_interval_is_refused():
    w = np.tile(np.eye(3)[None], (2, 1, 1))
    lo, hi = -np.ones((2, 3)), np.ones((2, 3))
    hi[1, 0] = np.inf
    with pytest.raises(InputError, match='lower/upper: non-finite'):
        capacity_margin(w, lo, hi)
    shared_hi = np.array([1.0, np.inf, 1.0])
    with pytest.raises(InputError, match='lower/upper: non-finite'):
        capacity_margin(w, -np.ones(3), shared_hi)


def test_closure_bounds_keep_the_sign_pattern_entry_by_entry():
    lo = np.array([0.0, -2.0, 0.5, 1.0, -1.0])
    hi = np.array([3.0, 4.0, 0.5, 0.0, -0.5])      # entry 3 empty, entry 4 negative only
    ulo, uhi = closure_bounds(lo, hi)
    np.testing.assert_array_equal(ulo, [0.0, -1.0, 0.0, 0.0, -1.0])
    np.testing.assert_array_equal(uhi, [1.0, 1.0, 1.0, 0.0, 0.0])


def test_contains_judges_each_wrench_of_a_batch():
    cube = polytope(CUBE_W, -np.ones(3), np.ones(3))
    w = np.array([[0.5, 0.5, 0.5], [0.5, 1.2, 0.5], [0.0, 0.0, -1.0], [2.0, 2.0, 2.0]])
    assert cube.contains(w).tolist() == [True, False, True, False]


def test_one_non_finite_slider_acceleration_is_refused():
    robot = load_robot('lab_4prpr')
    with pytest.raises(InputError, match='slider_accel: contains non-finite'):
        slider_accelerations(robot, [0.0, np.nan, 0.0, 0.0])
    jac = wrench_jacobian(robot, [0.1, 0.0, 0.0])
    with pytest.raises(InputError, match='slider_accel: expected one finite'):
        jac.equality_rhs(np.array([0.0, 0.0, np.inf, 0.0]))
    np.testing.assert_allclose(jac.equality_rhs(np.array([1.0, 0.0, 0.0, -2.0])),
                               robot.slider_mass * [1.0, 0.0, 0.0, -2.0])
    with pytest.raises(InputError, match='slider_accel: expected one finite acceleration per slider'):
        jac.equality_rhs(np.array([1.0, 0.0, 0.0]))          # one short
    with pytest.raises(InputError, match='slider_accel: expected one finite acceleration per slider'):
        jac.equality_rhs(np.zeros((4, 4)))                   # a batch: one configuration at a time


def test_one_undrivable_slider_acceleration_in_a_batch_is_refused():
    status = ('active', 'passive', 'locked')
    acc = np.zeros((4, 3))
    acc[:, 0] = 1.0                                 # the active slider may accelerate
    check_drivable_slider_accel(acc, 'statics', status)
    acc[2, 1] = 0.5                                 # one passive entry in one configuration
    with pytest.raises(InputError, match=r'slider_accel\[1\] = 0.5 m/s\^2: that slider is passive'):
        check_drivable_slider_accel(acc, 'statics', status)
    acc[2, 1] = 0.0
    acc[3, 2] = -0.25
    with pytest.raises(InputError, match=r'slider_accel\[2\] = -0.25 m/s\^2: that slider is locked'):
        check_drivable_slider_accel(acc, 'statics', status)
    with pytest.raises(InputError, match=r"slider_accel\[0\] = 1.0 m/s\^2: the 'paper' formulation"):
        check_drivable_slider_accel(acc, 'paper', status)


def test_robot_margins_of_a_batch_equal_the_single_pose_margins_with_a_box():
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(11)
    poses = np.column_stack([rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.2, 0.2, 6)])
    box = [[-2.0, -1.0, -0.1], [3.0, 1.0, 0.1]]
    batch = robot_capacity_margin(robot, poses, required=box)
    single = [float(robot_capacity_margin(robot, p, required=box)) for p in poses]
    np.testing.assert_allclose(batch, single, atol=1e-12)
    point = robot_capacity_margin(robot, poses, required=[0.5, 0.0, 0.0])
    assert np.all(batch < point)                    # a box is harder to hold than its centre


def test_a_negative_required_wrench_is_not_the_zero_wrench():
    assert is_zero_wrench(None) and is_zero_wrench([0.0, 0.0, 0.0])
    for w in ([-1.0, 0.0, 0.0], [0.0, -1e-9, 0.0], [0.0, 0.0, 2.0]):
        assert not is_zero_wrench(w)
        assert feasibility_threshold(w, 100.0) < 0 < feasibility_threshold(None, 100.0)
    assert not is_zero_wrench([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])     # a box around the origin


def test_polytope_bounds_of_the_wrong_length_are_refused_by_name():
    with pytest.raises(InputError, match='upper: expected shape'):
        polytope(CUBE_W, [0.0, 0.0, 0.0], [1.0, 1.0])
    with pytest.raises(InputError, match='lower: expected shape'):
        polytope(CUBE_W, [0.0, 0.0], [1.0, 1.0, 1.0])


def test_finite_generators_whose_sum_overflows_are_not_called_non_finite():
    w = np.eye(3) * 1e308                   # every entry finite, their sum is not
    with np.errstate(all='ignore'):
        margin = capacity_margin(w, -np.ones(3), np.ones(3))
    assert margin.shape == ()


# ------------------------------------------------------------------------------------------------
# shapes of the bounds and generators that take their own path
# ------------------------------------------------------------------------------------------------

def test_per_pose_upper_bounds_with_one_shared_lower_row_match_a_pose_by_pose_loop():
    rng = np.random.default_rng(11)
    w = rng.normal(size=(5, 3, 5))
    lower = np.full(5, 0.2)
    upper = rng.uniform(1.0, 3.0, size=(5, 5))                # one upper row per pose
    req = RequiredWrenchSet(np.array([0.1, -0.1, 0.02]), np.array([0.05, 0.05, 0.01]))
    got = capacity_margin(w, lower, upper, req)
    each = np.array([capacity_margin(w[p], lower, upper[p], req) for p in range(5)])
    assert len(set(np.round(each, 9))) == 5                   # the rows really differ
    np.testing.assert_allclose(got, each, rtol=1e-12, atol=1e-12)
    got_lo = capacity_margin(w, -upper, -lower, req)          # and the mirror: per-pose lower rows
    np.testing.assert_allclose(got_lo, [capacity_margin(w[p], -upper[p], -lower, req) for p in range(5)],
                               rtol=1e-12, atol=1e-12)


def test_one_six_row_matrix_is_a_spatial_wrench_set():
    from rcdpr_ros.core.spatial_statics import capacity_margin6
    rng = np.random.default_rng(5)
    w = rng.normal(size=(6, 8))
    lo, hi = np.zeros(8), np.full(8, 2.0)
    want = capacity_margin6(w, lo, hi)
    assert np.isfinite(want)
    assert capacity_margin(w, lo, hi) == want
    np.testing.assert_array_equal(capacity_margin(w[None], lo, hi), [want])


def test_zonotope_halfspaces_of_one_generator_or_one_inverted_bound_are_empty():
    from rcdpr_ros.core.aws import zonotope_halfspaces
    g = np.array([[1.0, 0.0, 0.3, 0.2], [0.0, 1.0, -0.2, 0.4], [0.1, -0.1, 1.0, 0.3]])
    lo, hi = np.zeros(4), np.ones(4)
    a, b = zonotope_halfspaces(g, lo, hi)
    assert a.shape[1] == 3 and a.shape[0] == b.shape[0] >= 6
    for bad in (0, 3):                                        # one entry inverted, the others fine
        h = hi.copy()
        h[bad] = -1.0
        a, b = zonotope_halfspaces(g, lo, h)
        assert a.shape == (0, 3) and b.shape == (0,)
    a, b = zonotope_halfspaces(g[:, :1], lo[:1], hi[:1])      # one generator: a segment, no facets
    assert a.shape == (0, 3) and b.shape == (0,)
    a, b = zonotope_halfspaces(g[:, :2], lo[:2], hi[:2])      # two: a flat parallelogram, its plane both ways
    n = np.cross(g[:, 0], g[:, 1])
    n /= np.linalg.norm(n)
    np.testing.assert_allclose(np.abs(a @ n), [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(a[0], -a[1], atol=1e-12)
    np.testing.assert_allclose(b, [0.0, 0.0], atol=1e-12)


def test_a_flat_polytope_has_zero_volume_and_a_scalar_generator_is_refused():
    g = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])     # every image in the z = 0 plane
    p = polytope(g, np.zeros(3), np.ones(3))
    assert p.degenerate and not p.empty and p.volume == 0.0 and len(p.images) == 8
    one = polytope(np.zeros((3, 2)), np.zeros(2), np.ones(2))             # a single point
    assert one.degenerate and one.volume == 0.0 and len(one.vertices) == 1
    with pytest.raises(InputError, match=r'^generators: expected shape \(\.\.\., 3, 0\), got \(\)$'):
        polytope(5.0, [0.0], [1.0])


def test_closure_intervals_take_the_given_sliders_and_refuse_a_batch_of_them():
    from rcdpr_ros.core.aws import closure_intervals
    robot = load_robot('paper_4prpr')
    home = robot.home_sliders()
    position = [0.05, -0.03]
    assert closure_intervals(robot, position, home, samples=181) == closure_intervals(robot, position, samples=181)
    moved = home + 0.3 * (robot.slider_travel_min - home)
    assert closure_intervals(robot, position, moved, samples=181) != closure_intervals(robot, position, samples=181)
    with pytest.raises(InputError, match=r'sliders: expected one coordinate per slider \(4,\), got shape \(2, 4\)'):
        closure_intervals(robot, position, np.stack([home, home]))


def test_effective_tension_bounds_with_one_acceleration_per_pose_equal_the_single_pose_calls():
    # a batch of geometries with one slider-acceleration vector per pose (P, k) broadcasts over the
    # batch, not over a single pose; large accelerations make the slider force limits bind
    from rcdpr_ros.core.kinematics import cable_geometry
    from rcdpr_ros.core.wrench import effective_tension_bounds
    robot = load_robot('lab_4prpr')
    rng = np.random.default_rng(5)
    count = 6
    poses = np.column_stack([rng.uniform(-0.3, 0.3, count), rng.uniform(-0.2, 0.2, count),
                             rng.uniform(-0.2, 0.2, count)])
    sliders = rng.uniform(robot.slider_travel_min, robot.slider_travel_max, (count, robot.n_sliders))
    acc = rng.normal(0.0, 200.0, (count, robot.n_sliders))
    lo, hi = effective_tension_bounds(robot, cable_geometry(robot, poses, sliders), acc)
    assert lo.shape == hi.shape == (count, robot.n_cables)
    binding = 0
    for p in range(count):
        lo1, hi1 = effective_tension_bounds(robot, cable_geometry(robot, poses[p], sliders[p]), acc[p])
        np.testing.assert_array_equal(lo[p], lo1)
        np.testing.assert_array_equal(hi[p], hi1)
        binding += int(np.sum(lo1 > robot.tension_min) + np.sum(hi1 < robot.tension_max))
    assert binding > 0


def test_wrench_kernel_names_the_pose_when_it_has_too_many_values():
    from rcdpr_ros.core.wrench import WrenchKernel
    robot = load_robot('paper_4prpr')
    kernel = WrenchKernel(robot)
    with pytest.raises(InputError, match=r'^pose: '):
        kernel.update([0.0, 0.0, 0.0, 0.0], robot.home_sliders())
    with pytest.raises(InputError, match=r'^sliders: '):
        kernel.update([0.0, 0.0, 0.0], list(robot.home_sliders()) + [0.0])


@pytest.mark.parametrize('pose, sliders, field', [
    (5.0, None, 'pose'),                              # no length
    (['x', 0.0, 0.0], None, 'pose'),                  # not a number
    ([None, 0.0, 0.0], None, 'pose'),                 # not convertible
    ([0.0, 0.0, 0.0], [None, 0.1, 0.2, 0.3], 'sliders'),
    ([0.0, 0.0, 0.0], 0.5, 'sliders')])
def test_the_kernel_names_the_field_of_a_configuration_that_is_no_numbers(pose, sliders, field):
    from rcdpr_ros.core.wrench import WrenchKernel
    kernel = WrenchKernel(load_robot('paper_4prpr'))
    with pytest.raises(InputError, match=f'^{field}: expected'):
        kernel.update(pose, sliders)
    assert kernel.pose is None


def test_a_required_wrench_set_is_read_only():
    req = RequiredWrenchSet(np.array([1.0, 2.0, 0.5]), np.array([0.1, 0.2, 0.3]))
    for arr in (req.center, req.half_widths):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 9.0


@pytest.mark.parametrize('phi_range', [[[0.0, 1.0]], [[0.0, 1.0], [1.0, 2.0]], [0.5, 0.5], [1.0, -1.0]])
def test_closure_intervals_refuse_a_phi_range_that_is_not_one_increasing_pair(phi_range):
    from rcdpr_ros.core.aws import closure_intervals
    with pytest.raises(InputError, match=r'^phi_range: expected \(lo, hi\) with lo < hi'):
        closure_intervals(load_robot('paper_4rpr'), [0.0, 0.0], phi_range=phi_range)


def test_a_closure_interval_that_starts_at_the_range_start_starts_there():
    # statics closure of paper_3rpr_1prpr at the centre: |phi| <= 0.3960814 rad. Scanned from -0.2 (closed)
    # to 1.0 (not closed): the interval starts at the scan start, and ends at the bisected boundary
    from rcdpr_ros.core.aws import closure_intervals
    robot = load_robot('paper_3rpr_1prpr')
    intervals = closure_intervals(robot, [0.0, 0.0], phi_range=(-0.2, 1.0), samples=61)
    assert len(intervals) == 1 and intervals[0][0] == -0.2
    assert intervals[0][1] == pytest.approx(0.3960814, abs=2e-7)
    assert closure_intervals(robot, [0.0, 0.0], phi_range=(-1.0, 0.2), samples=61)[0] == \
        [pytest.approx(-0.3960814, abs=2e-7), 0.2]


def test_a_flat_polytope_has_no_triangles_nor_facets():
    g = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    p = polytope(g, np.zeros(3), np.ones(3))
    assert p.degenerate and p.triangles.shape == (0, 3) and p.A.shape == (0, 3) and p.b.shape == (0,)
    assert p.summary()['facets'] == 0


def test_the_summary_counts_the_facets_of_the_polytope():
    # a box: 6 facets (the generators are the axes)
    p = polytope(np.diag([1.0, 2.0, 3.0]), np.zeros(3), np.ones(3))
    assert p.A.shape == (6, 3) and p.summary()['facets'] == 6 and p.summary()['volume'] == pytest.approx(6.0)


def test_parallel_generators_give_no_facet_normal_of_their_own():
    # g1 and g2 = 2 g1 are parallel: their pair has no normal and is dropped; the pairs (g1, g3) and
    # (g2, g3) remain (the same normal twice), each as +-n: four finite rows of unit length
    from rcdpr_ros.core.aws import zonotope_halfspaces
    g = np.array([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    A, b = zonotope_halfspaces(g, np.zeros(3), np.ones(3))
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(b))
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0, atol=1e-12)
    assert A.shape == (4, 3)


def _flat_margin_oracle(g, lo, hi, point):
    """Signed distance of ``point`` to the nearest edge of a zonotope in the z = 0 plane: every
    generator's in-plane normal (both signs), the support of the zonotope along it minus the point's."""
    best = np.inf
    for k in range(g.shape[1]):
        u = np.cross([0.0, 0.0, 1.0], g[:, k])
        u /= np.linalg.norm(u)
        for v in (u, -u):
            support = sum(max(v @ g[:, j] * lo[j], v @ g[:, j] * hi[j]) for j in range(g.shape[1]))
            best = min(best, support - v @ point)
    return best


def test_a_short_generator_of_a_flat_set_keeps_its_edge_whatever_the_batch():
    # a unit square in the z = 0 plane with a third generator 1e-5 long along (1, -1): it cuts the corners
    # (0, 0) and (1, 1) by a short edge of normal (1, 1). Seen from (2, 2) that edge is the nearest, at
    # -sqrt(2); without it the margin would be -1. The edge counts for one configuration as for many
    d = 1e-5
    g = np.array([[1.0, 0.0, d / np.sqrt(2)], [0.0, 1.0, -d / np.sqrt(2)], [0.0, 0.0, 0.0]])
    lo, hi, point = np.zeros(3), np.ones(3), np.array([2.0, 2.0, 0.0])
    expected = _flat_margin_oracle(g, lo, hi, point)
    assert expected == pytest.approx(-np.sqrt(2.0), abs=1e-9)
    assert _flat_margin_oracle(g[:, :2], lo[:2], hi[:2], point) == pytest.approx(-1.0)
    req = RequiredWrenchSet(center=point)
    for batch in (1, 2, 7):
        np.testing.assert_allclose(capacity_margin(np.stack([g] * batch), lo, hi, req), expected, atol=1e-9)
