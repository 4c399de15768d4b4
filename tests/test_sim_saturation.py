"""The rig's ``saturation`` diagnostic: a slider homed at a travel end is not a saturation (no DDS)."""
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import RigSimulator, SimParameters
from rcdpr_ros.ros.sim_hardware import SimHardware

ROBOT = load_robot('lab_4prpr')


def _status(sim):
    st = SimHardware._saturation_status(ROBOT, sim, ROBOT.name)
    return st, {kv.key: kv.value for kv in st.values}


def test_sliders_homed_at_their_travel_ends_are_not_a_warning():
    sim = RigSimulator(ROBOT, SimParameters())
    sim.advance(0.2)                                 # the safe hold at power-up, every slider at a travel end
    assert not sim.saturation().at_end_stop.any()
    st, values = _status(sim)
    assert st.level == DiagnosticStatus.OK, st.message
    assert values['at_end_stop'] == '[]'
    assert st.message == 'within limits'


def test_a_slider_driven_into_its_end_stop_is_a_warning():
    sim = RigSimulator(ROBOT, SimParameters())
    sim.set_command(np.r_[np.full(4, 10.0), [40.0, 0.0, 0.0, 0.0]])   # slider1 pushed outwards
    sim.advance(0.3)
    at = sim.saturation().at_end_stop
    assert at[0] and not at[1:].any(), at
    st, values = _status(sim)
    assert st.level == DiagnosticStatus.WARN and 'at end stop: slider1' in st.message, st.message
    assert values['at_end_stop'] == '[slider1]'
