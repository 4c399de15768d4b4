"""The rig's ``saturation`` diagnostic: a slider homed at its end stop is not a saturation (no DDS)."""
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import RigSimulator, SimParameters, end_stop_loads
from rcdpr_ros.ros.sim_hardware import END_STOP_LOAD_N, SimHardware

ROBOT = load_robot('lab_4prpr')


def _status(sim):
    st = SimHardware._saturation_status(ROBOT, sim, ROBOT.name)
    return st, {kv.key: kv.value for kv in st.values}


def test_sliders_homed_at_their_end_stops_are_reported_but_not_a_warning():
    sim = RigSimulator(ROBOT, SimParameters())
    sim.advance(0.2)                                 # the safe hold at power-up, every slider at a stop
    assert sim.saturation().at_end_stop.all()
    np.testing.assert_array_equal(end_stop_loads(ROBOT, sim.state, sim.applied_command), 0.0)
    st, values = _status(sim)
    assert st.level == DiagnosticStatus.OK, st.message
    assert values['at_end_stop'] == '[slider1, slider2, slider3, slider4]'
    assert 'resting at an end stop' in st.message


def test_a_slider_driven_into_its_end_stop_is_a_warning():
    sim = RigSimulator(ROBOT, SimParameters())
    sim.set_command(np.r_[np.full(4, 10.0), [40.0, 0.0, 0.0, 0.0]])   # slider1 pushed outwards
    sim.advance(0.3)
    loads = end_stop_loads(ROBOT, sim.state, sim.applied_command)
    assert loads[0] > 10.0 and np.all(loads[1:] == 0.0), loads
    st, values = _status(sim)
    assert st.level == DiagnosticStatus.WARN and 'driven into its end stop: slider1' in st.message, st.message
    assert float(values['end_stop_load_n'].strip('[]').split(',')[0]) > END_STOP_LOAD_N
