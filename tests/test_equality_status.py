"""The slider status of each equilibrium row is data (``equality_status``), not parsed back from its name."""
import dataclasses

import numpy as np
import pytest

from rcdpr_ros.core.allocation import AllocationProblem
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.spatial_statics import spatial_wrench_jacobian
from rcdpr_ros.core.wrench import WrenchKernel, wrench_jacobian

MIX = ('active', 'passive', 'locked', 'active')


def test_jacobian_and_kernel_carry_the_status_of_each_row():
    robot = load_robot('paper_4prpr').with_slider_status(MIX)
    jac = wrench_jacobian(robot, np.zeros(3))
    assert jac.equality_status == ('active', 'passive', 'active')
    assert jac.equality_names == ('active:slider1', 'passive:slider2', 'active:slider4')   # display only
    np.testing.assert_array_equal(jac.equality_sliders, [0, 1, 3])
    assert WrenchKernel(robot).equality_status == jac.equality_status
    assert wrench_jacobian(robot, np.zeros(3), formulation='paper').equality_status == ()


def test_from_jacobian_reads_the_status_field_not_the_row_names():
    robot = load_robot('paper_4prpr').with_slider_status(MIX)
    # display names that say nothing about the status: the check still knows which slider may move
    jac = dataclasses.replace(wrench_jacobian(robot, np.zeros(3)), equality_names=('row a', 'row b', 'row c'))
    problem = AllocationProblem.from_jacobian(jac, np.zeros(3), slider_accel=[0.5, 0.0, 0.0, -0.25])
    np.testing.assert_allclose(problem.equality_rhs, jac.equality_mass * np.array([0.5, 0.0, -0.25]))
    with pytest.raises(InputError, match=r'slider_accel\[1\] = 0.5 .*passive'):
        AllocationProblem.from_jacobian(jac, np.zeros(3), slider_accel=[0.0, 0.5, 0.0, 0.0])
    with pytest.raises(InputError, match=r'slider_accel\[2\] = 0.5 .*locked'):
        AllocationProblem.from_jacobian(jac, np.zeros(3), slider_accel=[0.0, 0.0, 0.5, 0.0])
    # the status decides, whatever the names claim
    lying = dataclasses.replace(jac, equality_names=('passive:slider1', 'active:slider2', 'active:slider4'))
    with pytest.raises(InputError, match=r'slider_accel\[1\]'):
        AllocationProblem.from_jacobian(lying, np.zeros(3), slider_accel=[0.0, 0.5, 0.0, 0.0])


def test_spatial_jacobian_carries_the_status_too():
    robot = load_robot('spatial_8prpr')
    jac = spatial_wrench_jacobian(robot, [0.3, 0.2, 1.1, 0.0, 0.1, 0.0])
    assert jac.equality_status == tuple(robot.slider_status[j] for j in jac.equality_sliders)
    assert len(jac.equality_status) == jac.equality_matrix.shape[0] > 0
