"""The fast paths give the reference paths' answers to round-off.

* ``WrenchKernel`` (scalar single-pose Jacobian into preallocated buffers) against ``wrench_jacobian``
  for every bundled robot, an 8-cable robot, both frames and every slider status;
* the hot path of a control cycle (kernel + ``TensionAllocator.solve_fast``) against the reference
  cycle (``wrench_jacobian`` + ``solve_fast``) along a path;
* the fused sweep (geometry once per pose) against the reference margin of the same poses.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

from rcdpr_ros.core.allocation import TensionAllocator
from rcdpr_ros.core.errors import GeometryError, InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.wrench import WrenchKernel, wrench_jacobian

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))
from _common import eight_cable_robot  # noqa: E402

BUNDLED = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr')
STATUS_MIXES = (None, ('passive', 'active', 'locked', 'active'), ('passive',) * 4)


def robots():
    out = []
    for name in BUNDLED:
        base = load_robot(name)
        for mix in STATUS_MIXES:
            out.append(base if mix is None else base.with_slider_status(mix))
    out.append(eight_cable_robot())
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


@pytest.mark.parametrize('robot_name', ('paper_4prpr', 'lab_4prpr', 'eight'))
def test_hot_cycle_equals_reference_cycle(robot_name):
    robot = eight_cable_robot() if robot_name == 'eight' else load_robot(robot_name)
    kernel = WrenchKernel(robot, 'world')
    fast, ref = TensionAllocator(), TensionAllocator()
    t = 0.02 * np.arange(60)
    poses = np.column_stack([0.08 * np.sin(1.3 * t), 0.05 * np.sin(0.7 * t), 0.05 * np.sin(0.9 * t)])
    rhs = np.zeros(len(kernel.equality_names))
    optimal = 0
    for k, pose in enumerate(poses):
        jac = wrench_jacobian(robot, pose, None, frame='world')
        mid = 0.5 * (jac.lower + jac.upper)
        wrench = jac.matrix @ (mid * (0.8 + 0.1 * np.sin(k + np.arange(mid.size))))
        kernel.update(pose)
        x_fast, st_fast = fast.solve_fast(kernel.matrix, wrench, kernel.lower, kernel.upper, robot.n_cables,
                                          kernel.equality_matrix, rhs)
        x_ref, st_ref = ref.solve_fast(jac.matrix, wrench, jac.lower, jac.upper, robot.n_cables,
                                       jac.equality_matrix, rhs)
        assert st_fast == st_ref
        np.testing.assert_allclose(x_fast, x_ref, rtol=0, atol=1e-10)
        optimal += st_fast == 'optimal'
    assert optimal > 0


@pytest.mark.parametrize('name', BUNDLED)
def test_fused_statics_generators_equal_the_reference_functions(name):
    from rcdpr_ros.core.kinematics import cable_geometry
    from rcdpr_ros.core.reconfiguration import statics_generators
    from rcdpr_ros.core.wrench import effective_tension_bounds, wrench_matrix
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
