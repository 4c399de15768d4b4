"""The fast paths give the reference paths' answers to round-off.

* ``WrenchKernel`` (scalar single-pose Jacobian into preallocated buffers) against ``wrench_jacobian``
  for every bundled robot, an 8-cable robot, both frames and every slider status;
* the control cycle (kernel + ``TensionAllocator.solve_kernel``) against the reference cycle
  (``wrench_jacobian`` + ``AllocationProblem.from_jacobian`` + ``TensionAllocator.solve``) on seeded random
  configurations with feasible, infeasible and least-violation cycles, and bitwise against
  ``solve_fast`` on the same buffers;
* the fused sweep (geometry once per pose) against the reference margin of the same poses.
"""

import numpy as np
import pytest

from rcdpr_ros.core.allocation import AllocationProblem, AllocationSettings, TensionAllocator
from rcdpr_ros.core.errors import GeometryError, InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import WrenchKernel, effective_tension_bounds, wrench_jacobian

from problems import eight_cable_robot, fixed_anchor_robot

BUNDLED = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr')
STATUS_MIXES = (None, ('passive', 'active', 'locked', 'active'), ('passive',) * 4)


def robots():
    out = []
    for name in BUNDLED:
        base = load_robot(name)
        for mix in STATUS_MIXES:
            out.append(base if mix is None else base.with_slider_status(mix))
    out.append(eight_cable_robot())
    out += [fixed_anchor_robot(0), fixed_anchor_robot(1)]    # no slider joint at all, and exactly one
    return out


def configurations(robot, count, seed):
    rng = np.random.default_rng(seed)
    half = 0.15 * min(robot.frame_size)
    poses = np.column_stack([rng.uniform(-half, half, count), rng.uniform(-half, half, count),
                             rng.uniform(-0.4, 0.4, count)])
    sliders = rng.uniform(robot.slider_travel_min, robot.slider_travel_max, (count, robot.n_sliders))
    return poses, sliders


@pytest.mark.parametrize('frame', ('world', 'platform'))
def test_kernel_equals_wrench_jacobian_to_round_off(frame):
    checked = 0
    for robot in robots():
        kernel = WrenchKernel(robot, frame)
        poses, sliders = configurations(robot, 8, seed=3)
        for pose, s in zip(poses, sliders):
            ref = wrench_jacobian(robot, pose, s, frame=frame)
            stacked = kernel.update(pose, s)
            assert stacked is kernel.stacked
            np.testing.assert_allclose(kernel.matrix, ref.matrix, rtol=0, atol=1e-14)
            np.testing.assert_allclose(kernel.equality_matrix, ref.equality_matrix, rtol=0, atol=1e-14)
            np.testing.assert_allclose(kernel.lengths, ref.geometry.lengths, rtol=1e-15, atol=0)
            np.testing.assert_allclose(kernel.rail_projection, ref.geometry.rail_projection, rtol=0, atol=1e-14)
            checked += 1
        assert kernel.equality_names == ref.equality_names
        np.testing.assert_array_equal(kernel.equality_sliders, ref.equality_sliders)
        np.testing.assert_array_equal(kernel.equality_mass, ref.equality_mass)
        np.testing.assert_array_equal(kernel.lower, ref.lower)
        np.testing.assert_array_equal(kernel.upper, ref.upper)
        assert kernel.columns == ref.columns
        acc = np.linspace(-0.3, 0.4, robot.n_sliders)
        active_only = np.where([st == 'active' for st in robot.slider_status], acc, 0.0)
        np.testing.assert_array_equal(kernel.equality_rhs(active_only), ref.equality_rhs(active_only))
    assert checked == 8 * len(robots())


def test_kernel_home_sliders_lists_and_jacobian_object():
    robot = load_robot('paper_4prpr')
    kernel = WrenchKernel(robot, 'world')
    kernel.update([0.03, -0.02, 0.2])          # home sliders, plain list
    ref = wrench_jacobian(robot, [0.03, -0.02, 0.2], None, frame='world')
    np.testing.assert_allclose(kernel.matrix, ref.matrix, rtol=0, atol=1e-14)
    jac = kernel.jacobian()
    np.testing.assert_array_equal(jac.matrix, kernel.matrix)
    assert jac.matrix is not kernel.matrix and jac.frame == 'world' and jac.formulation == 'statics'
    np.testing.assert_allclose(jac.geometry.lengths, kernel.lengths, rtol=1e-15)


def test_kernel_rejects_bad_input_naming_the_field():
    robot = load_robot('paper_4prpr')
    kernel = WrenchKernel(robot)
    with pytest.raises(InputError, match='pose'):
        kernel.update([0.0, float('nan'), 0.0])
    with pytest.raises(InputError, match='sliders'):
        kernel.update([0.0, 0.0, 0.0], [0.1, 0.2, float('inf'), 0.0])
    with pytest.raises(InputError, match='sliders'):
        kernel.update([0.0, 0.0, 0.0], [0.1, 0.2])
    with pytest.raises(InputError, match='pose'):
        kernel.update([0.0, 0.0])
    with pytest.raises(InputError, match='frame'):
        WrenchKernel(robot, 'body')
    # exit point on the attachment: the reference raises GeometryError, so does the kernel
    s = robot.home_sliders()
    corner = robot.rail_origins[:, 0] + s[0] * robot.rail_directions[:, 0] - robot.attachments[:, 0]
    pose = [corner[0], corner[1], 0.0]
    with pytest.raises(GeometryError):
        wrench_jacobian(robot, pose, s)
    with pytest.raises(GeometryError, match='cable1'):
        kernel.update(pose, s)


def cycle_requests(robot, count, seed):
    """Seeded random configurations, wrenches and slider accelerations of a control loop: mostly feasible
    wrenches (tensions inside the bounds that keep every slider in equilibrium, mapped through the
    Jacobian), every 5th far beyond the rig's capacity (least violation with exact slider rows) and every
    7th with slider accelerations beyond the force limits (the slider rows themselves cannot be met: the
    weighted least-violation stage)."""
    rng = np.random.default_rng(seed)
    poses, sliders = configurations(robot, count, seed)
    active = [j for j, st in enumerate(robot.slider_status) if st == 'active']
    out = []
    for k in range(count):
        jac = wrench_jacobian(robot, poses[k], sliders[k], frame='world')
        acc = np.zeros(robot.n_sliders)
        acc[active] = rng.uniform(-0.5, 0.5, len(active))
        lo, hi = effective_tension_bounds(robot, jac.geometry, acc)
        t = lo + rng.uniform(0.2, 0.8, lo.size) * (hi - lo) if np.all(lo <= hi) else jac.lower[:robot.n_cables]
        wrench = jac.matrix[:, :robot.n_cables] @ t
        if k % 5 == 4:
            wrench = wrench * 40.0 + rng.normal(0.0, 50.0, 3)
        if k % 7 == 6 and active:
            acc[active] = 5e4
        out.append((poses[k], sliders[k], wrench, acc))
    return out


def fast_path_robots():
    """Robots of the control cycle: 4 cables with active sliders (paper_4prpr, lab_4prpr), a mix of slider
    statuses, and 8 cables with fixed anchors."""
    return [load_robot('paper_4prpr'), load_robot('lab_4prpr'),
            load_robot('paper_4prpr').with_slider_status(('passive', 'active', 'locked', 'active')),
            eight_cable_robot()]


@pytest.mark.parametrize('index', range(4))
def test_kernel_cycle_equals_the_reference_cycle(index):
    """WrenchKernel + solve_kernel against wrench_jacobian + TensionAllocator.solve (the reference path, its
    own persistent allocator) on a seeded sequence with feasible, infeasible and least-violation cycles;
    the kernel also sits still for some cycles (only the wrench changes).

    Every cycle: the same status, and the same bits as the reference allocation of the kernel's own
    matrices. Against the reference Jacobian (which differs by an ulp: ``np.hypot`` against a rounded
    ``sqrt``): the same tensions and slider forces to 1e-9 N wherever the answer is determined to that;
    where the slider rows cannot be met (the weighted least-squares stage, slider residuals of ~1e3 N),
    the wrench part of the answer is determined only to the round-off of that residual, and there the
    slider residual must agree."""
    robot = fast_path_robots()[index]
    kernel = WrenchKernel(robot, 'world')
    fast, ref, same_input = TensionAllocator(), TensionAllocator(), TensionAllocator()
    statuses, weighted = {}, 0
    for k, (pose, s, wrench, acc) in enumerate(cycle_requests(robot, 60, seed=11 + index)):
        if k % 4 != 3:          # every 4th cycle reuses the previous configuration
            kernel.update(pose, s)
            jac = wrench_jacobian(robot, pose, s, frame='world')
        expected = ref.solve(AllocationProblem.from_jacobian(jac, wrench, slider_accel=acc))
        rhs = kernel.equality_rhs(acc)
        x, status = fast.solve_kernel(kernel, wrench, rhs)
        twin = same_input.solve(AllocationProblem(matrix=kernel.matrix, wrench=wrench, lower=kernel.lower,
                                                  upper=kernel.upper, n_cables=robot.n_cables,
                                                  equality_matrix=kernel.equality_matrix, equality_rhs=rhs))
        assert status == expected.status == twin.status, k
        np.testing.assert_array_equal(x, twin.x)
        assert np.all(x >= kernel.lower) and np.all(x <= kernel.upper)
        if expected.residual.equality > 1e-6:       # slider rows not met: the weighted stage
            weighted += 1
            res = kernel.equality_matrix @ x - rhs
            assert np.linalg.norm(res) == pytest.approx(expected.residual.equality, rel=1e-9)
        else:
            np.testing.assert_allclose(x[:robot.n_cables], expected.tensions, rtol=0, atol=1e-9)
            np.testing.assert_allclose(x[robot.n_cables:], expected.slider_forces, rtol=0, atol=1e-9)
        statuses[status] = statuses.get(status, 0) + 1
        if status == 'optimal':
            assert fast.last_solver == 'daqp' and fast.last_message == ''
    assert statuses.get('optimal', 0) >= 30 and statuses.get('infeasible_least_violation', 0) >= 10
    assert weighted >= 5


def test_kernel_cycle_equals_solve_fast_bitwise_and_shares_its_state():
    """solve_kernel is solve_fast on the kernel's buffers: the same bits at every cycle; a solve_fast call
    of another problem in between (the same persistent model) does not leave solve_kernel with a stale
    matrix; reset() starts cold."""
    robot = load_robot('lab_4prpr')
    kernel = WrenchKernel(robot, 'world')
    fast, ref = TensionAllocator(), TensionAllocator()
    other = wrench_jacobian(robot, [0.2, -0.1, 0.05], None, frame='world')
    for k, (pose, s, wrench, acc) in enumerate(cycle_requests(robot, 40, seed=5)):
        kernel.update(pose, s)
        rhs = kernel.equality_rhs(acc)
        x_ref, st_ref = ref.solve_fast(kernel.matrix, wrench, kernel.lower, kernel.upper, robot.n_cables,
                                       kernel.equality_matrix, rhs)
        x, st = fast.solve_kernel(kernel, wrench, rhs)
        assert st == st_ref and fast.last_solver == ref.last_solver
        np.testing.assert_array_equal(x, x_ref)
        np.testing.assert_array_equal(fast.x_prev, x)
        if k % 9 == 8:       # both allocators solve another problem of the same shape
            for alloc in (fast, ref):
                alloc.solve_fast(other.matrix, other.matrix @ (0.5 * (other.lower + other.upper)), other.lower,
                                 other.upper, robot.n_cables, other.equality_matrix, None)
        if k == 20:
            fast.reset()
            ref.reset()


@pytest.mark.parametrize('solver, settings', [('daqp', AllocationSettings(max_step=5.0, rate_weight=0.3)),
                                              ('quadprog', None)])
def test_kernel_cycle_with_other_settings_is_solve_fast(solver, settings):
    """With a rate limit and rate term, or another solver, solve_kernel is solve_fast every call."""
    robot = load_robot('paper_4prpr')
    kernel = WrenchKernel(robot, 'world')
    fast, ref = TensionAllocator(solver, settings), TensionAllocator(solver, settings)
    for pose, s, wrench, acc in cycle_requests(robot, 20, seed=8):
        kernel.update(pose, s)
        rhs = kernel.equality_rhs(acc)
        x_ref, st_ref = ref.solve_fast(kernel.matrix, wrench, kernel.lower, kernel.upper, robot.n_cables,
                                       kernel.equality_matrix, rhs)
        x, st = fast.solve_kernel(kernel, wrench, rhs)
        assert st == st_ref
        np.testing.assert_array_equal(x, x_ref)


def test_kernel_cycle_refuses_bad_input_naming_the_field():
    robot = load_robot('lab_4prpr')
    kernel = WrenchKernel(robot, 'world')
    alloc = TensionAllocator()
    with pytest.raises(InputError, match='no configuration'):
        alloc.solve_kernel(kernel, [1.0, 0.0, 0.0])
    with pytest.raises(InputError, match='kernel'):
        alloc.solve_kernel(wrench_jacobian(robot, np.zeros(3)), [1.0, 0.0, 0.0])
    kernel.update([0.0, 0.0, 0.0])
    x0, st0 = alloc.solve_kernel(kernel, [5.0, 0.0, 0.0])
    assert st0 == 'optimal'
    inf = float('inf')
    for wrench, rhs, field in (([1.0, float('nan'), 0.0], None, 'wrench'), ([1.0, 0.0], None, 'wrench'),
                               ('abc', None, 'wrench'), ([1.0, 0.0, 0.0], [0.0, 0.0, inf, 0.0], 'equality_rhs'),
                               ([1.0, 0.0, 0.0], [0.0, 0.0], 'equality_rhs')):
        with pytest.raises(InputError, match=field):
            alloc.solve_kernel(kernel, wrench, rhs)
    # the refused requests left the allocator as it was: the next answer is the reference's
    ref = TensionAllocator()
    ref.solve_fast(kernel.matrix, np.array([5.0, 0.0, 0.0]), kernel.lower, kernel.upper, 4, kernel.equality_matrix)
    x, st = alloc.solve_kernel(kernel, np.array([6.0, 1.0, 0.0]))
    x_ref, st_ref = ref.solve_fast(kernel.matrix, np.array([6.0, 1.0, 0.0]), kernel.lower, kernel.upper, 4,
                                   kernel.equality_matrix)
    assert st == st_ref == 'optimal'
    np.testing.assert_array_equal(x, x_ref)


@pytest.mark.parametrize('name', BUNDLED)
def test_fused_statics_generators_equal_the_reference_functions(name):
    from rcdpr_ros.core.kinematics import cable_geometry
    from rcdpr_ros.core.reconfiguration import statics_generators
    from rcdpr_ros.core.wrench import wrench_matrix
    for mix in STATUS_MIXES:
        robot = load_robot(name) if mix is None else load_robot(name).with_slider_status(mix)
        poses, sliders = configurations(robot, 300, seed=5)
        mats, lo, hi, lengths = statics_generators(robot, poses, sliders)
        g = cable_geometry(robot, poses, sliders)
        # the reference's operations in its order: bitwise the same values (so sweeps and planner
        # decisions at round-off ties are those of the reference)
        np.testing.assert_array_equal(mats, wrench_matrix(robot, poses, sliders, 'platform', geometry=g))
        ref_lo, ref_hi = effective_tension_bounds(robot, g)
        np.testing.assert_array_equal(lo, ref_lo)
        np.testing.assert_array_equal(hi, ref_hi)
        np.testing.assert_array_equal(lengths, g.lengths)


@pytest.mark.parametrize('formulation', ('statics', 'paper'))
def test_sweep_margin_with_one_geometry_equals_the_reference_composition(formulation):
    from rcdpr_ros.core.aws import robot_capacity_margin
    from rcdpr_ros.core.reconfiguration import cable_lengths_ok, configuration_margin_and_lengths
    for name in ('paper_4prpr', 'lab_4prpr', 'paper_3rpr_1prpr'):
        robot = load_robot(name)
        poses, sliders = configurations(robot, 400, seed=9)
        # every 7th pose puts cable 1 at 5 mm (below its length limit; the paper robots' frames are too
        # small for a cable beyond l_max)
        for q in range(0, poses.shape[0], 7):
            c, s = np.cos(poses[q, 2]), np.sin(poses[q, 2])
            b = robot.attachments[:, 0]
            exit0 = robot.rail_origins[:, 0] + (sliders[q, 0] if 0 in robot.slider_chains else 0.0) \
                * robot.rail_directions[:, 0]
            poses[q, :2] = exit0 - np.array([c * b[0] - s * b[1], s * b[0] + c * b[1]]) - [0.005, 0.0]
        margin, ok = configuration_margin_and_lengths(robot, poses, sliders, formulation)
        ref_ok = cable_lengths_ok(robot, poses, sliders)
        np.testing.assert_array_equal(ok, ref_ok)
        assert 0 < ok.sum() < ok.size
        ref = np.full(ok.size, -np.inf)
        ref[ref_ok] = robot_capacity_margin(robot, poses[ref_ok], sliders[ref_ok], formulation)
        np.testing.assert_array_equal(margin, ref)


@pytest.mark.parametrize('name', ('lab_4prpr', 'eight'))
def test_allocation_loop_runs_the_kernel_path_and_gives_the_reference_answers(name, monkeypatch):
    """AllocationLoop (the allocator node's cycle) allocates world-frame commands with solve_kernel on its
    WrenchKernel every cycle; commands, statuses and achieved wrenches are the reference path's
    (wrench_jacobian + AllocationProblem.from_jacobian + solve with the loop's slider accelerations),
    in both frames, with moving slider targets and an infeasible request now and then."""
    from rcdpr_ros.core.allocation_loop import AllocationLoop
    from rcdpr_ros.core.kinematics import cable_lengths
    robot = eight_cable_robot() if name == 'eight' else load_robot(name)
    settings = AllocationSettings(tension_reference=0.4 * float(robot.tension_max[0]))
    loop, ref = AllocationLoop(robot, settings=settings), TensionAllocator(settings=settings)
    calls = {'kernel': 0}
    solve_kernel = loop.allocator.solve_kernel

    def counting(*args, **kwargs):
        calls['kernel'] += 1
        return solve_kernel(*args, **kwargs)
    monkeypatch.setattr(loop.allocator, 'solve_kernel', counting)
    rng = np.random.default_rng(21)
    s0 = robot.home_sliders()
    statuses = set()
    for k in range(40):
        pose = np.array([0.05 * np.sin(0.2 * k), 0.03 * np.cos(0.3 * k), 0.04 * np.sin(0.25 * k)])
        sliders = s0 + 0.01 * np.sin(0.1 * k + np.arange(robot.n_sliders))
        loop.update_state(sliders, cable_lengths(robot, pose, sliders), 0.02 * np.ones(robot.n_sliders),
                          stamp=0.01 * k)
        if k == 5:
            active = [robot.slider_names[j] for j in robot.active_sliders]
            assert loop.set_slider_targets(active, 0.9 * s0[list(robot.active_sliders)], now=0.05) == []
        frame = 'platform' if k % 6 == 5 else 'world'
        est = loop.estimate
        jac = wrench_jacobian(robot, est.pose, est.sliders, frame=frame)
        mid = 0.5 * (jac.lower[:robot.n_cables] + jac.upper[:robot.n_cables])
        wrench = jac.matrix[:, :robot.n_cables] @ (mid * (0.9 + 0.1 * rng.uniform(-1, 1, robot.n_cables)))
        if k % 8 == 7:
            wrench = 30.0 * wrench + [5.0, -3.0, 0.4]
        out = loop.command(wrench, frame, now=0.01 * k)
        expected = ref.solve(AllocationProblem.from_jacobian(jac, wrench, slider_accel=out.slider_accel))
        assert out.status == expected.status, k
        np.testing.assert_allclose(out.command, expected.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(out.achieved, expected.achieved_wrench, rtol=0, atol=1e-9)
        statuses.add(out.status)
    assert statuses == {'optimal', 'infeasible_least_violation'}
    assert calls['kernel'] == 40 - 40 // 6      # every world-frame command
    np.testing.assert_allclose(loop.jacobian.matrix, wrench_jacobian(robot, est.pose, est.sliders, frame='world')
                               .matrix, rtol=0, atol=1e-14)
