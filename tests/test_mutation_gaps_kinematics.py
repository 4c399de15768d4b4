"""Kinematics behaviour that mutation testing showed no test pinned down: the FK iteration count,
its damping, ``limit_problems`` with a slack ``tol > 0``, and validity checks fed partly bad input."""
import copy

import numpy as np
import pytest
import yaml

from rcdpr_ros.core.errors import ConfigError, GeometryError, InputError, KinematicsError, RcdprError
from rcdpr_ros.core.kinematics import (as_array, cable_geometry, cable_length_problems, cable_lengths,
                                       forward_kinematics, inverse_kinematics, limit_problems)
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict

ROBOT = 'lab_4prpr'


@pytest.mark.parametrize('max_iterations', [1, 2, 3, 7])
def test_fk_runs_exactly_max_iterations_when_the_step_test_never_fires(max_iterations):
    # tolerance 0: "step < tolerance" never holds, so the loop runs to its end; the exact lengths of a
    # nearby start are matched to round-off after one step, which counts as converged.
    robot = load_robot(ROBOT)
    pose = np.array([0.12, -0.08, 0.1])
    res = forward_kinematics(robot, cable_lengths(robot, pose), initial_pose=pose + [1e-7, -1e-7, 1e-7],
                             tolerance=0.0, max_iterations=max_iterations)
    assert res.iterations == max_iterations
    np.testing.assert_allclose(res.pose, pose, atol=1e-9)


def test_fk_stops_at_the_first_small_step():
    robot = load_robot(ROBOT)
    pose = np.array([0.12, -0.08, 0.1])
    res = forward_kinematics(robot, cable_lengths(robot, pose), initial_pose=pose, tolerance=1e-10)
    assert res.iterations == 1 and res.converged and res.residual < 1e-12


def test_fk_on_inconsistent_lengths_stops_at_the_least_squares_point_and_says_so():
    # lengths that no pose has: the first steps raise the cost, the damping grows until the steps
    # shrink below the tolerance at a least-squares point; its residual is refused
    robot = load_robot(ROBOT)
    lengths = cable_lengths(robot, [0.1, 0.0, 0.0]) * np.array([1.0, 1.0, 1.0, 1.6])
    with pytest.raises(KinematicsError) as err:
        forward_kinematics(robot, lengths, initial_pose=[0.1, 0.0, 0.0], max_iterations=40)
    assert 8 <= err.value.iterations < 40          # damped steps first, then it stops by itself
    assert err.value.residual > 0.1


def test_fk_from_a_flipped_start_raises_the_damping_and_still_converges():
    # from phi = 3 rad (the platform turned by ~150 degrees) the first Gauss-Newton steps raise the
    # cost; only the raised damping (several rejected steps) leads to the true pose
    robot = load_robot(ROBOT)
    pose = np.array([0.3, 0.25, 0.35])
    lengths = cable_lengths(robot, pose)
    res = forward_kinematics(robot, lengths, initial_pose=[0.3, 0.25, 3.0], max_iterations=200)
    np.testing.assert_allclose(res.pose, pose, atol=1e-8)
    assert res.iterations >= 8                     # six rejected steps before the first accepted one
    plain = forward_kinematics(robot, lengths, initial_pose=pose + 1e-3)
    assert res.iterations > plain.iterations


# ------------------------------------------------------------------------------------------------
# limit_problems with a slack
# ------------------------------------------------------------------------------------------------

def test_limit_problems_honours_a_positive_slack_on_every_check():
    robot = load_robot(ROBOT)
    tol = 1e-3
    travel_max = robot.slider_travel_max[0]
    s = robot.home_sliders().copy()
    s[0] = travel_max + 0.5 * tol
    pose = np.array([0.0, 0.0, 0.0])
    assert limit_problems(robot, pose, s, tol=tol) == []
    assert [p for p in limit_problems(robot, pose, s, tol=0.25 * tol) if p.startswith('sliders[0]')]
    s[0] = robot.slider_travel_min[0] - 0.5 * tol
    assert limit_problems(robot, pose, s, tol=tol) == []
    assert limit_problems(robot, pose, s, tol=0.25 * tol)
    # platform corner just outside the frame edge (x = 1 m): corner at x + 0.2
    s = robot.home_sliders()
    edge = robot.frame_half[0] - 0.5 * robot.platform.width
    near = np.array([edge + 0.5 * tol, 0.0, 0.0])
    assert not [p for p in limit_problems(robot, near, s, tol=tol) if 'corner' in p]
    assert [p for p in limit_problems(robot, near, s, tol=0.25 * tol) if 'corner' in p]
    # and along y (y = 1 m edge, corner at y + 0.15)
    edge_y = robot.frame_half[1] - 0.5 * robot.platform.height
    near_y = np.array([0.0, -(edge_y + 0.5 * tol), 0.0])
    assert not [p for p in limit_problems(robot, near_y, s, tol=tol) if 'corner' in p]
    assert [p for p in limit_problems(robot, near_y, s, tol=0.25 * tol) if 'corner' in p]


def test_cable_length_limits_with_a_slack():
    robot = load_robot(ROBOT)
    tol = 1e-3
    over = robot.length_max + np.array([0.5 * tol, 0.0, 0.0, 0.0])
    assert cable_length_problems(robot, over, tol) == []
    assert len(cable_length_problems(robot, over, 0.25 * tol)) == 1
    under = robot.length_min - np.array([0.0, 0.5 * tol, 0.0, 0.0])
    assert cable_length_problems(robot, under, tol) == []
    assert cable_length_problems(robot, under, 0.25 * tol)[0].startswith('cable length cable2 =')
    # through limit_problems: a rig whose cable 3 may be at most 1 mm shorter than at this pose
    pose, s = np.array([0.1, 0.05, 0.0]), robot.home_sliders()
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path(ROBOT).read_text()))
    length = float(cable_lengths(robot, pose, s)[2])
    raw['chains'][2]['joints'][2]['length'] = [0.05, length - 0.5 * tol]
    short = robot_from_dict(raw, source='short_cable3')
    assert not [p for p in limit_problems(short, pose, s, tol=tol) if 'cable length' in p]
    assert [p for p in limit_problems(short, pose, s, tol=0.25 * tol) if p.startswith('cable length cable3')]


# ------------------------------------------------------------------------------------------------
# partly bad input
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('value', [np.nan, np.inf, -np.inf])
def test_one_non_finite_coordinate_is_refused(value):
    robot = load_robot(ROBOT)
    poses = np.zeros((4, 3))
    poses[2, 1] = value
    with pytest.raises(InputError, match='pose: contains non-finite'):
        cable_geometry(robot, poses)
    with pytest.raises(InputError, match='pose: contains non-finite'):
        as_array([0.1, value, 0.0], 'pose', (3,))
    sliders = robot.home_sliders().copy()
    sliders[1] = value
    with pytest.raises(InputError, match='sliders: contains non-finite'):
        cable_geometry(robot, [0.0, 0.0, 0.0], sliders)


def test_one_zero_length_cable_in_a_batch_is_refused_naming_it():
    robot = load_robot(ROBOT)
    s = robot.home_sliders()
    # cable 2 exit point (-0.95, 1.0), attachment (-0.2, 0.15): platform centre at (-0.75, 0.85)
    poses = np.array([[0.0, 0.0, 0.0], [-0.75, 0.85, 0.0], [0.1, 0.1, 0.0]])
    with pytest.raises(GeometryError, match='cable cable2: zero length'):
        cable_geometry(robot, poses, np.broadcast_to(s, (3, 4)))
    assert cable_geometry(robot, poses[[0, 2]], np.broadcast_to(s, (2, 4))).lengths.shape == (2, 4)


def test_fk_refuses_one_non_positive_length():
    robot = load_robot(ROBOT)
    lengths = cable_lengths(robot, [0.0, 0.0, 0.0])
    for bad in (0.0, -0.1):
        one = lengths.copy()
        one[3] = bad
        with pytest.raises(InputError, match='lengths: must be > 0'):
            forward_kinematics(robot, one)


def test_kinematics_error_defaults_say_nothing_was_measured():
    err = KinematicsError('no estimate yet')
    assert err.iterations == 0 and np.isnan(err.residual) and str(err) == 'no estimate yet'
    assert isinstance(err, RcdprError)


def test_a_two_cable_robot_never_reaches_the_cold_start_it_cannot_constrain():
    # cold_start_poses keeps an empty list for fewer than three cables; the loader now refuses such a
    # robot first (fewer chains than DOF + 1), naming the count
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path(ROBOT).read_text()))
    raw['chains'] = raw['chains'][:2]
    with pytest.raises(ConfigError, match=r'two_cables\.chains: 2 chain\(s\) cannot fully constrain'):
        robot_from_dict(raw, source='two_cables')


def test_pivot_angle_on_a_slanted_rail_is_measured_from_the_rail():
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path(ROBOT).read_text()))
    raw['chains'][0]['joints'][0]['rail'].update(direction=[0.6, -0.8], home=0.2)
    robot = robot_from_dict(raw, source='slanted')
    pose = np.array([0.1, -0.05, 0.2])
    joints = inverse_kinematics(robot, pose)
    g = cable_geometry(robot, pose)
    d, inward = np.array([0.6, -0.8]), -g.directions[:, 0]          # rail, exit point -> attachment
    assert np.cos(joints.theta2[0]) == pytest.approx(float(d @ inward), abs=1e-12)
    assert np.sin(joints.theta2[0]) == pytest.approx(float(d[0] * inward[1] - d[1] * inward[0]), abs=1e-12)


# ------------------------------------------------------------------------------------------------
# the FK cold start against an independent orientation scan, away from the origin
# ------------------------------------------------------------------------------------------------

def _scan_residuals(robot, lengths, sliders, samples=144):
    """Least-squares position (numpy lstsq, not the normal equations) and length residual on the
    orientation grid of ``cold_start_poses``, computed here from the exit points and attachments."""
    from rcdpr_ros.core.kinematics import exit_points
    a = exit_points(robot, sliders)
    phis = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    out = []
    for phi in phis:
        c, s = np.cos(phi), np.sin(phi)
        e = a - np.array([[c, -s], [s, c]]) @ robot.attachments
        mat = 2.0 * (e[:, 1:] - e[:, :1]).T
        if np.linalg.cond(mat) > 1e6:            # exit points in line at this orientation: no position
            continue
        rhs = np.sum(e[:, 1:] ** 2, axis=0) - np.sum(e[:, 0] ** 2) - lengths[1:] ** 2 + lengths[0] ** 2
        p = np.linalg.lstsq(mat, rhs, rcond=None)[0]
        out.append((phi, p, np.max(np.abs(np.hypot(*(e - p[:, None])) - lengths))))
    return out


def _travel(fractions):
    return lambda robot: robot.slider_travel_min + np.array(fractions) * (robot.slider_travel_max -
                                                                          robot.slider_travel_min)


@pytest.mark.parametrize('name, pose, sliders_of', [
    ('lab_4prpr', [0.23, -0.11, -np.pi + 77 * 2 * np.pi / 144], lambda robot: robot.home_sliders()),
    ('paper_4prpr', [-0.075, 0.0, -0.3], _travel([0.9375, 0.40625, 0.0625, 0.375])),
    # at phi = 0 the exit points of cables 1 and 2 coincide, and those of 3 and 4: the four lie on one
    # line, the position is undetermined there and that orientation is skipped
    ('lab_4prpr', [0.35, -0.05, 0.02], lambda robot: np.array([0.2, -0.2, 0.3, 0.7])),
])
def test_cold_start_poses_are_the_local_minima_of_an_independent_scan(name, pose, sliders_of):
    robot = load_robot(name)
    sliders = sliders_of(robot)
    lengths = cable_lengths(robot, pose, sliders)
    scan = _scan_residuals(robot, lengths, sliders)
    res = np.array([r for _, _, r in scan])
    n = len(res)
    minima = [k for k in range(n) if res[k] <= res[k - 1] and res[k] <= res[(k + 1) % n]]
    expected = [scan[k] for k in sorted(minima, key=lambda k: res[k])[:3]]
    from rcdpr_ros.core.kinematics import cold_start_poses
    starts = cold_start_poses(robot, lengths, sliders)
    assert starts.shape == (len(expected), 3)
    np.testing.assert_allclose(starts[:, 2], [phi for phi, _, _ in expected], atol=1e-12)
    np.testing.assert_allclose(starts[:, :2], np.array([p for _, p, _ in expected]), atol=1e-9)


def test_cold_start_on_a_grid_orientation_is_the_exact_pose_away_from_the_origin():
    # phi on the scan grid: the linear position solve is exact there, so the best start is the pose
    from rcdpr_ros.core.kinematics import cold_start_poses
    robot = load_robot(ROBOT)
    pose = np.array([0.23, -0.11, -np.pi + 77 * 2 * np.pi / 144])
    starts = cold_start_poses(robot, cable_lengths(robot, pose))
    np.testing.assert_allclose(starts[0], pose, atol=1e-9)


def test_fk_cold_start_keeps_the_start_with_the_lowest_residual(monkeypatch):
    # noisy lengths: every cold start converges to the least-squares pose, with residuals that
    # differ in the last digits; whatever order the starts come in, the result is the start with the
    # lowest residual (not the first, not the last). Which start wins depends on the platform's
    # round-off, so every order is tried rather than one.
    import itertools

    from rcdpr_ros.core import kinematics
    robot = load_robot('paper_4prpr')
    pose = np.array([-0.075, 0.0, -0.3])
    sliders = robot.slider_travel_min + np.array([0.9375, 0.40625, 0.0625, 0.375]) * \
        (robot.slider_travel_max - robot.slider_travel_min)
    lengths = cable_lengths(robot, pose, sliders) + np.array([2e-4, -1e-4, 1e-4, -2e-4])
    starts = kinematics.cold_start_poses(robot, lengths, sliders)
    assert len(starts) == 3
    each = [forward_kinematics(robot, lengths, sliders, initial_pose=s0, residual_limit=1.0) for s0 in starts]
    assert len({r.residual for r in each}) == 3
    best = min(each, key=lambda r: r.residual)
    for order in itertools.permutations(range(3)):
        monkeypatch.setattr(kinematics, 'cold_start_poses', lambda *a, **k: [starts[i] for i in order])
        cold = forward_kinematics(robot, lengths, sliders, residual_limit=1.0)
        assert cold.residual == best.residual and cold.iterations == best.iterations, order
        np.testing.assert_array_equal(cold.pose, best.pose)


def test_fk_gives_up_when_the_damping_passes_1e8():
    # lengths of 1e200 m: every trial step overflows the cost, so each one is rejected and the
    # damping grows tenfold from 1e-6; the 15th rejection takes it past 1e8 and ends the search
    robot = load_robot(ROBOT)
    with np.errstate(over='ignore', invalid='ignore'), pytest.raises(KinematicsError) as err:
        forward_kinematics(robot, np.full(4, 1e200), initial_pose=[0.3, -0.2, 0.1], max_iterations=50)
    assert err.value.iterations == 15


def test_fk_keeps_the_first_of_equally_good_cold_starts(monkeypatch):
    # the orientation scan lists its starts best first, so among starts that converge to the same
    # residual the first one's answer is kept. The solver is replaced by one that converges at every
    # start with one residual (its answer: the start itself, its iteration count: the start's rank)
    from rcdpr_ros.core import kinematics
    robot = load_robot(ROBOT)
    starts = [np.array([0.1, -0.1, 0.2]), np.array([-0.2, 0.1, 0.0]), np.array([0.05, 0.05, -0.3])]
    monkeypatch.setattr(kinematics, 'cold_start_poses', lambda *a, **k: [s.copy() for s in starts])
    rank = {tuple(s): k for k, s in enumerate(starts)}
    monkeypatch.setattr(kinematics, '_levenberg_marquardt',
                        lambda robot, lengths, s, x0, tol, it: (x0.copy(), 1e-5, 1 + rank[tuple(x0)], True))
    fk = forward_kinematics(robot, cable_lengths(robot, [0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(fk.pose, starts[0])
    assert (fk.residual, fk.iterations) == (1e-5, 1)


def test_fk_starts_at_the_frame_centre_when_the_scan_finds_no_start(monkeypatch):
    from rcdpr_ros.core import kinematics
    robot = load_robot(ROBOT)
    seen = []
    real = kinematics._levenberg_marquardt

    def recording(robot, lengths, s, x0, tol, it):
        seen.append(np.array(x0))
        return real(robot, lengths, s, x0, tol, it)

    monkeypatch.setattr(kinematics, 'cold_start_poses', lambda *a, **k: np.zeros((0, 3)))
    monkeypatch.setattr(kinematics, '_levenberg_marquardt', recording)
    pose = np.array([0.12, -0.08, 0.1])
    fk = forward_kinematics(robot, cable_lengths(robot, pose))
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0], np.zeros(3))
    np.testing.assert_allclose(fk.pose, pose, atol=1e-9)


def test_limits_exactly_at_their_slack_are_inside():
    # a cable length at l_max + tol or l_min - tol, a slider at its travel end +- tol: inside, to the
    # last bit; one ulp further out: outside
    robot = load_robot(ROBOT)
    tol = 1e-3
    at = np.array([robot.length_max[0] + tol, robot.length_min[1] - tol, 1.0, 1.0])
    assert cable_length_problems(robot, at, tol) == []
    out = at.copy()
    out[0], out[1] = np.nextafter(at[0], np.inf), np.nextafter(at[1], -np.inf)
    assert [p.split(' = ')[0] for p in cable_length_problems(robot, out, tol)] == \
        [f'cable length {robot.cable_names[0]}', f'cable length {robot.cable_names[1]}']
    s = robot.home_sliders()
    s[0], s[1] = robot.slider_travel_max[0] + tol, robot.slider_travel_min[1] - tol
    pose = np.array([0.05, -0.02, 0.03])
    assert not [p for p in limit_problems(robot, pose, s, tol) if p.startswith('sliders')]
    s[0], s[1] = np.nextafter(s[0], np.inf), np.nextafter(s[1], -np.inf)
    assert [p.split(' (')[0] for p in limit_problems(robot, pose, s, tol) if p.startswith('sliders')] == \
        ['sliders[0]', 'sliders[1]']


def test_cold_start_poses_are_empty_when_no_orientation_determines_a_position(monkeypatch):
    # every exit point at the origin and every attachment arm zero (both patched): the position
    # equations of all cables are the same one at every orientation, so the scan has no start at all
    from rcdpr_ros.core import kinematics
    robot = load_robot(ROBOT)
    monkeypatch.setattr(kinematics, 'exit_points', lambda robot, s: np.zeros((2, robot.n_cables)))
    monkeypatch.setattr(kinematics, 'rotation', lambda phi: np.zeros(np.shape(phi) + (2, 2)))
    starts = kinematics.cold_start_poses(robot, np.ones(robot.n_cables))
    assert isinstance(starts, np.ndarray) and starts.shape == (0, 3)
