"""Regression tests for robustness bugs found by the bad-input / property tests.

Each docstring states the input and what used to happen; the assertion is the fixed behaviour.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rcdpr_ros.core import sim, wrench
from rcdpr_ros.core.allocation import STATUS_OPTIMAL, TensionAllocator
from rcdpr_ros.core.errors import ConfigError, InputError, RcdprError
from rcdpr_ros.core.robot import load_robot

ROBOT = load_robot('lab_4prpr')
NAN = math.nan


# --- allocation.py -----------------------------------------------------------------------------------

def test_solve_fast_with_lower_above_upper_after_a_warm_solve_raises():
    """TensionAllocator.solve_fast: after one good solve, lower = upper + 1 returns x = upper with status
    'optimal' (the warm DAQP model accepts inconsistent bounds, the clip then pins x to upper, and the
    hot path does not check the residual); the docstring promises InputError like AllocationProblem."""
    jac = wrench.wrench_jacobian(ROBOT, np.array([0.1, -0.05, 0.1]))
    allocator = TensionAllocator()
    args = dict(matrix=jac.matrix, wrench=np.array([1.0, -2.0, 0.1]), lower=jac.lower, upper=jac.upper, n_cables=4,
                equality_matrix=jac.equality_matrix, equality_rhs=np.zeros(4))
    assert allocator.solve_fast(**args)[1] == STATUS_OPTIMAL
    args['lower'] = jac.upper + 1.0
    with pytest.raises(InputError):
        x, status = allocator.solve_fast(**args)
        print('returned', x, status, 'wrench error', jac.matrix @ x - args['wrench'])


# --- sim.py ------------------------------------------------------------------------------------------

@pytest.mark.parametrize('dt', [NAN, 0.0, -1e-3])
def test_sim_step_rejects_a_bad_time_step(dt):
    """sim.step(dt=nan) returns a state full of NaN; dt = -1e-3 gives NaN in the pose."""
    with pytest.raises(InputError, match='dt'):
        with np.errstate(all='ignore'):
            sim.step(ROBOT, sim.SimState.at_rest(ROBOT), sim.SimCommand.hold(ROBOT, sim.SimParameters()), dt)


@pytest.mark.parametrize('kwargs', [{'dt': 'x'}, {'winch_time_constant': 'x'}, {'hold_tension': 'x'}])
def test_sim_parameters_of_the_wrong_type_are_config_errors(kwargs):
    """SimParameters(dt='x'): ValueError; hold_tension='x': TypeError."""
    with pytest.raises(ConfigError, match=list(kwargs)[0]):
        sim.SimParameters(**kwargs)


def test_non_numeric_actuator_command_is_an_input_error():
    """RigSimulator.set_command('abc'): ValueError from np.asarray, not InputError."""
    with pytest.raises(RcdprError):
        sim.RigSimulator(ROBOT).set_command('abc')


@pytest.mark.parametrize('magnitude', [1e20, 1e100, 1e300])
def test_least_violation_keeps_slider_equilibrium_for_absurd_wrenches(magnitude):
    """TensionAllocator: for |w| >= ~1e20 N the least-violation answer comes from the BVLS fallback
    ('two_stage:lsq_linear_bvls+daqp'), which trades the slider-equilibrium rows against the wrench rows:
    equality residual 37 N on lab_4prpr at the centre (1e6 N keeps it at 5e-16 via 'daqp_eq'). The slider
    forces stay inside their limits but no longer balance their cables' rail pull: the carriages would be
    dragged. Expected: equilibrium rows exact on every path."""
    jac = wrench.wrench_jacobian(ROBOT, np.zeros(3))
    with np.errstate(all='ignore'):
        result = TensionAllocator().solve_safe(matrix=jac.matrix, wrench=np.array([magnitude, 0.0, 0.0]),
                                               lower=jac.lower, upper=jac.upper, n_cables=4,
                                               equality_matrix=jac.equality_matrix)
    assert result.residual.equality < 1e-9, (result.solver, result.residual)
