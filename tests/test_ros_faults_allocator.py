"""tension_allocator under bad input and faults, over real DDS (loopback only).

The probe plays the rig: it publishes ``joint_states`` computed by the core at a known pose (so each
scenario controls exactly what the allocator sees), sends ``wrench_command`` and audits **every**
``actuator_commands`` message on arrival (finite, one value per labelled actuator, inside that
actuator's limits). Each scenario asserts that the node is still alive, answers the next good message,
says what went wrong (log and ``/diagnostics``) and that no command was ever out of bounds.

The helpers of this module are shared by the other ``test_ros_faults_*`` and ``test_ros_load`` files.
"""
from __future__ import annotations

import math
import re
import signal
import threading
import time
from typing import Callable

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from platform_motion import drift_and_peak_speed
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions, qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

ROBOT_NAME = 'lab_4prpr'
ROBOT = load_robot(ROBOT_NAME)
POSE = np.array([0.05, -0.03, 0.05])
START_TIMEOUT = 15.0


# ---------------------------------------------------------------------------------------------------
# shared helpers
# ---------------------------------------------------------------------------------------------------

def actuator_bounds(robot) -> dict:
    """name -> (lower, upper) of every actuator a command may contain (N)."""
    out = {c: (lo, hi) for c, lo, hi in zip(robot.cable_names, robot.tension_min, robot.tension_max)}
    out.update({s: (lo, hi) for s, lo, hi in zip(robot.slider_names, robot.slider_force_min, robot.slider_force_max)})
    return out


class CommandAudit:
    """Checks every ``actuator_commands`` message on arrival: labelled names, finite, within limits.

    Attributes
    ----------
    count : int
        Messages received.
    violations : list of str
        One line per bad message (empty when every command was valid).
    """

    def __init__(self, probe, robot, topic: str = 'actuator_commands'):
        self.robot = robot
        self.bounds = actuator_bounds(robot)
        self.count = 0
        self.violations: list = []
        self.arrivals: list = []
        self.latest = None
        self._lock = threading.Lock()
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)   # keep every sample
        probe.node.create_subscription(Float64MultiArray, topic, self._on, deep)

    def _on(self, msg: Float64MultiArray) -> None:
        now = time.monotonic()
        problem = None
        values = np.asarray(msg.data, dtype=float)
        if len(msg.layout.dim) == 1 and msg.layout.dim[0].label.startswith('actuators:'):
            names = tuple(msg.layout.dim[0].label[len('actuators:'):].split(','))
        else:
            names = self.robot.actuator_names
        if len(names) != values.shape[0]:
            problem = f'{values.shape[0]} values for {len(names)} actuators {names}'
        elif not np.all(np.isfinite(values)):
            problem = f'non-finite command {values.tolist()}'
        else:
            for name, v in zip(names, values):
                if name not in self.bounds:
                    problem = f'unknown actuator {name!r}'
                    break
                lo, hi = self.bounds[name]
                if not lo <= v <= hi:
                    problem = f'{name} = {v!r} outside [{lo}, {hi}]'
                    break
        with self._lock:
            self.count += 1
            self.arrivals.append(now)
            self.latest = values
            if problem:
                self.violations.append(problem)

    def count_since(self, t: float) -> int:
        with self._lock:
            return sum(1 for a in self.arrivals if a > t)

    def last_arrival(self) -> float:
        with self._lock:
            return self.arrivals[-1] if self.arrivals else -math.inf


def joint_state_arrays(robot, pose, sliders=None):
    """(names, positions, velocities, efforts) of a still rig at ``pose`` (sliders then cables)."""
    s = robot.home_sliders() if sliders is None else np.asarray(sliders, dtype=float)
    lengths = cable_geometry(robot, pose, s).lengths
    k, n = robot.n_sliders, robot.n_cables
    return list(robot.joint_names), np.r_[s, lengths], np.zeros(k + n), np.r_[np.zeros(k), np.full(n, 10.0)]


def joint_state_msg(robot, pose, sliders=None, stamp=None) -> JointState:
    names, pos, vel, eff = joint_state_arrays(robot, pose, sliders)
    return conversions.joint_state_from_arrays(names, pos, vel, eff, stamp=stamp)


class Feeder:
    """Publishes ``make(stamp)`` on a topic at ``rate`` Hz from a background thread (None: skip a cycle).

    ``make`` may be swapped at any time; :meth:`pause` / :meth:`resume` stop and restart the stream.
    """

    def __init__(self, probe, topic: str, msg_type, qos_profile, make: Callable, rate: float):
        self.probe = probe
        self.pub = probe.publisher(topic, msg_type, qos_profile)
        self.make = make
        self.period = 1.0 / rate
        self.sent = 0
        self.paused = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name=f'feeder-{topic}')
        self._thread.start()
        probe._feeders = getattr(probe, '_feeders', []) + [self]

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not self.paused:
                msg = self.make(self.probe.node.get_clock().now().to_msg())
                if msg is not None:
                    try:
                        self.pub.publish(msg)
                        self.sent += 1
                    except Exception:  # noqa: BLE001 - the context is shutting down
                        return
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def stop_feeders(probe) -> None:
    for f in getattr(probe, '_feeders', []):
        f.stop()


def wrench_msg(fx: float, fy: float, mz: float, frame: str = 'world', stamp=None, fz: float = 0.0) -> WrenchStamped:
    """A WrenchStamped built field by field (so NaN and inf can be sent)."""
    msg = WrenchStamped()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = float(fx), float(fy), float(fz)
    msg.wrench.torque.z = float(mz)
    return msg


def find_status(inbox, name: str, since: float = -1.0):
    """Newest DiagnosticStatus called ``name`` among the /diagnostics messages received after ``since``."""
    for msg in reversed(inbox.messages(since)):
        for st in msg.status:
            if st.name == name:
                return st
    return None


def status_values(st) -> dict:
    return {kv.key: kv.value for kv in st.values} if st is not None else {}


def wait_status(probe, inbox, name: str, predicate: Callable, timeout: float, since: float = -1.0):
    """Wait for any status ``name`` received after ``since`` that satisfies ``predicate``; returns the
    newest such status or None."""
    found = []

    def check():
        for msg in reversed(inbox.messages(since)):
            for st in msg.status:
                if st.name == name and predicate(st):
                    found.append(st)
                    return True
        return False

    probe.wait_for(check, timeout)
    return found[-1] if found else None


def vm_rss_kib(pid: int) -> int:
    """Resident set size of a process (kB) from /proc/<pid>/status."""
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


def sigkill(process) -> None:
    """SIGKILL one started node (by its PID) and wait for it to die."""
    process.send_signal(signal.SIGKILL)
    assert process.wait(5.0) == -signal.SIGKILL


def no_traceback(*processes) -> None:
    for p in processes:
        assert 'Traceback' not in p.output(), p.output()


class FullLoop:
    """The four nodes on ``lab_4prpr`` with the probe auditing every command and watching the true pose.

    Parameters
    ----------
    goal : (3,)
        First goal (x m, y m, phi rad), sent once the commands flow.
    """

    NODES = ('sim_hardware', 'model_node', 'tension_allocator', 'pose_controller')

    def __init__(self, ros_env, goal=(0.2, -0.1, 0.1), **parameters):
        self.env = ros_env
        self.parameters = {'robot': ROBOT_NAME, 'diagnostics_period_s': 0.2, **parameters}
        self.procs = {n: ros_env.start_node(n, parameters=self.parameters) for n in self.NODES}
        self.restarts = {n: 0 for n in self.NODES}
        self.probe = ros_env.probe()
        self.audit = CommandAudit(self.probe, ROBOT)
        self.pose = self.probe.subscribe('platform_pose', PoseStamped, qos.sensor_data())
        self.joints = self.probe.subscribe('joint_states', JointState, qos.sensor_data())
        self.diag = self.probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        self.goal_pub = self.probe.publisher('goal_pose', PoseStamped, qos.commands())
        assert self.probe.wait_for(lambda: self.audit.count > 10 and self.goal_pub.get_subscription_count() > 0,
                                   START_TIMEOUT), self.outputs()
        self.goal = None
        self.send_goal(goal)

    def outputs(self) -> str:
        return '\n'.join(f'--- {n}\n' + p.output()[-1500:] for n, p in self.procs.items())

    def send_goal(self, goal, attempts: int = 10) -> None:
        """Publish ``goal`` until the controller says it took it (its ``goal`` diagnostic names it).

        Re-sent every second: after a SIGKILL the dead controller's subscription still counts until its
        lease expires, so a goal published right after a restart can reach nobody (keep-last-1, volatile).
        """
        self.goal = np.array(goal, dtype=float)
        assert self.probe.wait_for(lambda: self.goal_pub.get_subscription_count() > 0, 10.0)
        def names_this_goal(status) -> bool:
            found = re.search(r'goal \(([^,]+), ([^,]+), ([^)]+)\) accepted', status.message)
            return found is not None and np.allclose([float(v) for v in found.groups()], self.goal, atol=6e-4)

        for _ in range(attempts):
            t = time.monotonic()
            self.goal_pub.publish(conversions.pose_to_msg(self.goal, 'world'))
            if wait_status(self.probe, self.diag, 'pose_controller: goal', names_this_goal, 1.0, since=t) is not None:
                return
        raise AssertionError(f'pose_controller never took the goal {self.goal}\n' + self.outputs())

    def true_pose(self) -> np.ndarray:
        return conversions.pose_from_msg(self.pose.latest)[0]

    def error(self) -> float:
        e = self.true_pose() - self.goal
        return float(max(abs(e[0]), abs(e[1]), abs(e[2])))

    def converged(self, timeout: float = 10.0, tol: float = 2e-3) -> bool:
        return self.probe.wait_for(lambda: self.pose.latest is not None and self.error() < tol, timeout)

    def tensions(self) -> np.ndarray:
        js = conversions.joint_state_to_arrays(self.joints.latest, ROBOT.joint_names)
        return js.select(ROBOT.cable_names).efforts

    def kill(self, node: str) -> None:
        sigkill(self.procs[node])

    def start(self, node: str) -> None:
        self.restarts[node] += 1
        self.procs[node] = self.env.start_node(node, name=f'{node}_{self.restarts[node]}',
                                               parameters=self.parameters)


# ---------------------------------------------------------------------------------------------------
# scenario set-up
# ---------------------------------------------------------------------------------------------------

class AllocatorRig:
    """tension_allocator fed by the probe: joint_states at 100 Hz, wrench_command at 50 Hz."""

    def __init__(self, ros_env, pose=POSE, wrench=(2.0, -1.0, 0.1), **parameters):
        params = {'robot': ROBOT_NAME, 'diagnostics_period_s': 0.1, **parameters}
        self.node = ros_env.start_node('tension_allocator', parameters=params)
        self.probe = ros_env.probe()
        self.pose = np.array(pose, dtype=float)
        self.audit = CommandAudit(self.probe, ROBOT)
        self.diag = self.probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        self.achieved = self.probe.subscribe('achieved_wrench', WrenchStamped, qos.commands())
        self.wrench = np.array(wrench, dtype=float)
        self.joints = Feeder(self.probe, 'joint_states', JointState, qos.sensor_data(), self.good_state, 100.0)
        self.wrenches = Feeder(self.probe, 'wrench_command', WrenchStamped, qos.commands(), self.good_wrench, 50.0)
        assert self.probe.wait_for(lambda: self.audit.count > 5, START_TIMEOUT), self.node.output()

    def good_state(self, stamp):
        return joint_state_msg(ROBOT, self.pose, stamp=stamp)

    def good_wrench(self, stamp):
        return wrench_msg(*self.wrench, stamp=stamp)

    def status(self, since=-1.0):
        return find_status(self.diag, 'tension_allocator: allocation', since)

    def commanding_again(self, timeout: float = 3.0) -> bool:
        t = time.monotonic()
        return self.probe.wait_for(lambda: self.audit.count_since(t) >= 3, timeout)

    def close(self) -> None:
        stop_feeders(self.probe)


@pytest.fixture
def rig(ros_env):
    r = AllocatorRig(ros_env)
    yield r
    r.close()


def _bad_states():
    names, pos, vel, eff = joint_state_arrays(ROBOT, POSE)
    k = ROBOT.n_sliders

    def msg(n=names, p=pos, v=vel, e=eff, stamp=None):
        m = JointState()
        if stamp is not None:
            m.header.stamp = stamp
        m.name, m.position, m.velocity, m.effort = list(n), [float(x) for x in p], [float(x) for x in v], \
            [float(x) for x in e]
        return m

    def with_position(index, value):
        p = pos.copy()
        p[index] = value
        return p

    return {
        # label: (message maker, text the log must contain)
        'nan_length': (lambda s: msg(p=with_position(k, math.nan), stamp=s), 'non-finite value nan'),
        'inf_slider': (lambda s: msg(p=with_position(0, math.inf), stamp=s), 'non-finite value inf'),
        'nan_velocity': (lambda s: msg(v=with_position(k + 1, math.nan), stamp=s), 'non-finite value nan'),
        'missing_joint': (lambda s: msg(n=names[:-1], p=pos[:-1], v=vel[:-1], e=eff[:-1], stamp=s),
                          'missing joint'),
        'duplicate_joint': (lambda s: msg(n=names[:-1] + [names[0]], stamp=s), 'duplicate joint names'),
        'length_mismatch': (lambda s: msg(p=pos[:-2], stamp=s), 'values for'),
        'velocity_mismatch': (lambda s: msg(v=vel[:3], stamp=s), 'values for'),
        'renamed_joints': (lambda s: msg(n=[f'x_{n}' for n in names], stamp=s), 'missing joint'),
        'inconsistent_lengths': (lambda s: msg(p=np.r_[pos[:k], 1.6 * pos[k:]], stamp=s), 'did not converge'),
        'negative_length': (lambda s: msg(p=with_position(k + 2, -0.5), stamp=s), 'must be > 0'),
        'empty': (lambda s: msg(n=[], p=[], v=[], e=[], stamp=s), 'missing joint'),
        # an encoder glitch: slider1 5 m along a rail of travel [-0.95, 0.95] m (was accepted and allocated
        # for, on a geometry with the exit point 4 m outside the frame)
        'slider_off_rail': (lambda s: msg(p=with_position(0, 5.0), stamp=s), 'outside its travel'),
    }


BAD_STATES = _bad_states()


def test_bad_joint_states_are_rejected_and_the_allocator_keeps_going(rig):
    """Each malformed joint_states stream for 0.4 s: logged with the field, never a bad command, the node
    answers the next good sample; a stream longer than state_timeout_s stops the commands (stale)."""
    for label, (make, text) in BAD_STATES.items():
        t_bad = time.monotonic()
        rig.joints.make = make
        time.sleep(0.4)
        assert rig.node.running, (label, rig.node.output())
        assert rig.node.wait_for_output(text, 2.0), (label, rig.node.output()[-3000:])
        # 0.4 s of bad samples > state_timeout_s (0.2 s): the allocator stopped commanding
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'not commanding' in s.message, 2.0, since=t_bad)
        assert st is not None and st.level == DiagnosticStatus.WARN, (label, st)
        assert text in st.message or 'last error' in st.message, (label, st.message)
        rig.joints.make = rig.good_state
        assert rig.commanding_again(), (label, rig.node.output()[-3000:])
    assert rig.audit.violations == []
    assert rig.audit.count > 50
    no_traceback(rig.node)


def _stops_commanding(rig, quiet_s: float = 0.6, within: float = 3.0) -> bool:
    """True when no command arrives for ``quiet_s`` seconds, within ``within`` seconds."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        t = time.monotonic()
        time.sleep(quiet_s)
        if rig.audit.count_since(t) == 0:
            return True
    return False


def test_stale_and_out_of_order_stamps_stop_the_commands_until_fresh_data_returns(rig):
    """stale_stamps: reject (default). Samples stamped 100 s ago and going backwards, then unstamped ones:
    not used, so after state_timeout_s the allocator stops commanding and says why (the rig's watchdog
    holds); fresh samples resume the loop by themselves. No exception escapes."""
    old = rig.probe.node.get_clock().now().nanoseconds * 1e-9 - 100.0
    counter = {'k': 0}

    def backwards(stamp):
        counter['k'] += 1
        return joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(old - counter['k'] * 0.5))

    for label, make in (('old, backwards', backwards),
                        ('unstamped', lambda s: joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(0.0)))):
        t = time.monotonic()
        rig.joints.make = make
        assert _stops_commanding(rig), label
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'not commanding' in s.message and 'stamp' in s.message, 2.0, since=t)
        assert st is not None, (label, rig.node.output()[-1500:])
        rig.joints.make = rig.good_state
        assert rig.commanding_again(), label
    assert rig.node.running and rig.audit.violations == []
    no_traceback(rig.node)


def test_stale_stamps_report_keeps_commanding(ros_env):
    """stale_stamps: report (drivers without a synchronised clock): old and backwards stamps are said
    on /diagnostics but the samples are used, and the commands go on within bounds."""
    rig = AllocatorRig(ros_env, stale_stamps='report')
    try:
        old = rig.probe.node.get_clock().now().nanoseconds * 1e-9 - 100.0
        counter = {'k': 0}

        def backwards(stamp):
            counter['k'] += 1
            return joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(old - counter['k'] * 0.5))

        t = time.monotonic()
        rig.joints.make = backwards
        time.sleep(0.5)
        assert rig.commanding_again()
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'stamp' in s.message and 'not commanding' not in s.message, 2.0, since=t)
        assert st is not None, rig.node.output()[-1500:]
        assert rig.node.running and rig.audit.violations == []
        no_traceback(rig.node)
    finally:
        rig.close()


def test_bad_wrench_commands_are_rejected_or_answered_in_bounds(rig):
    bad = [
        ('nan', wrench_msg(math.nan, 0.0, 0.0), 'non-finite'),
        ('inf', wrench_msg(0.0, -math.inf, 0.0), 'non-finite'),
        ('frame', wrench_msg(1.0, 0.0, 0.0, frame='base_link'), "'base_link'"),
        ('out_of_plane', wrench_msg(1.0, 0.0, 0.0, fz=5.0), 'out-of-plane'),
    ]
    rig.wrenches.pause()
    time.sleep(0.1)
    pub = rig.wrenches.pub
    for label, msg, text in bad:
        t = time.monotonic()
        for _ in range(5):
            pub.publish(msg)
            time.sleep(0.02)
        assert rig.audit.count_since(t) == 0, label   # a rejected request sends nothing
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'rejected' in s.message, 2.0, since=t)
        assert st is not None and st.level == DiagnosticStatus.WARN and text in status_values(st)['last_rejection'], \
            (label, st)
    assert rig.node.wait_for_output('wrench_command rejected', 1.0)   # (the log is throttled to 1/s)
    # absurd magnitudes: least-violation commands, inside the bounds, flagged infeasible
    for magnitude in (1e4, 1e12, 1e100, 1e300):
        t = time.monotonic()
        n0 = rig.audit.count
        pub.publish(wrench_msg(magnitude, -magnitude, 0.3 * magnitude))
        assert rig.probe.wait_for(lambda: rig.audit.count > n0, 2.0), magnitude
        if magnitude <= 1e12:   # (the first 1e100 solve may stall long enough for the state to go stale)
            st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                             lambda s: 'infeasible' in s.message, 2.0, since=t)
            assert st is not None and st.level == DiagnosticStatus.WARN, (magnitude, st)
    rig.wrenches.resume()
    assert rig.commanding_again()
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: s.level == DiagnosticStatus.OK and 'optimal' in s.message, 3.0)
    assert st is not None
    assert rig.audit.violations == [] and rig.node.running
    no_traceback(rig.node)


def test_parameter_updates_out_of_range_or_of_the_wrong_type_are_rejected_with_a_reason(rig):
    node = '/tension_allocator'
    cases = [
        ({'tension_reference': -5.0}, 'tension_reference'),
        ({'tension_reference': 'fifteen'}, 'tension_reference'),
        ({'tension_weight': 0.0}, 'tension_weight'),
        ({'max_step': -1.0}, 'max_step'),
        ({'max_step': math.nan}, 'max_step'),
        ({'slider_kp': math.inf}, 'slider_kp'),
        ({'state_timeout_s': 0.0}, 'state_timeout_s'),
        ({'slider_status': ['active', 'flying', 'active', 'active']}, 'slider_status'),
        ({'slider_status': ['active']}, 'slider_status'),
        ({'formulation': 'dynamics'}, 'formulation'),
        ({'hold_tension': [1.0, 2.0]}, 'hold_tension'),
    ]
    for values, name in cases:
        result = rig.probe.set_parameters(node, values)[0]
        assert not result.successful, (values, result)
        # rclpy itself refuses a value of another type, before the node's validators ("Wrong parameter
        # type, expected 'Type.DOUBLE' got 'Type.STRING'"): the result is per parameter, in order.
        assert name in result.reason or 'Wrong parameter type' in result.reason, (values, result.reason)
    ro = rig.probe.set_parameters(node, {'solver': 'osqp'})[0]
    assert not ro.successful and ('read-only' in ro.reason.lower() or 'read only' in ro.reason.lower()), ro.reason
    # the values in force did not change, and the node still commands
    current = rig.probe.get_parameters(node, ['tension_reference', 'state_timeout_s', 'formulation'])
    assert current == {'tension_reference': 15.0, 'state_timeout_s': 0.2, 'formulation': 'statics'}
    assert rig.commanding_again()
    # a valid update is applied on the next cycle
    assert rig.probe.set_parameters(node, {'max_step': 5.0})[0].successful
    assert rig.commanding_again()
    assert rig.audit.violations == [] and rig.node.running
    no_traceback(rig.node)


def test_state_watchdog_stops_commanding_and_recovers_by_itself(rig):
    rig.joints.pause()
    t = time.monotonic()
    time.sleep(0.6)
    # nothing commanded after the state went stale (timeout 0.2 s; allow one in-flight command)
    assert rig.audit.count_since(t + 0.3) == 0
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: 'not commanding' in s.message, 2.0, since=t)
    assert st is not None and st.level == DiagnosticStatus.WARN and 'joint_states' in st.message
    assert rig.node.wait_for_output('not commanding', 1.0)
    rig.joints.resume()
    assert rig.commanding_again()
    assert rig.node.wait_for_output('joint_states fresh: commanding', 2.0)
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: s.level == DiagnosticStatus.OK, 2.0, since=time.monotonic())
    assert st is not None
    assert rig.audit.violations == []


@pytest.mark.parametrize('pose', [
    (0.78, 0.0, 0.0),      # against the right edge: the cables pull almost in one direction
    (0.0, 0.83, 0.0),      # against the top rail: cables 1-2 nearly collinear with it
    (0.1, -0.1, 1.3),      # rotated far: closure lost
])
def test_singular_poses_are_reported_not_crashed_on(ros_env, pose):
    rig = AllocatorRig(ros_env, pose=pose, wrench=(0.0, 0.0, 0.0))
    try:
        t = time.monotonic()
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: int(status_values(s).get('commands', 0)) > 0, 3.0, since=t)
        assert st is not None and rig.node.running
        values = status_values(st)
        if int(values['infeasible']) > 0:
            assert st.level == DiagnosticStatus.WARN and 'least-violation' in st.message
        rig.wrench[:] = (30.0, 30.0, 2.0)
        assert rig.commanding_again()
        assert rig.audit.violations == [] and rig.audit.count >= 5
        no_traceback(rig.node)
    finally:
        rig.close()


def _goal(x, y, phi=0.0, frame='world', q=None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    if q is None:
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(phi / 2), math.cos(phi / 2)
    else:
        msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = q
    return msg


@pytest.mark.timeout(45)
def test_bad_goals_are_rejected_with_a_reason_and_the_platform_stays(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    bad = [
        ('outside the frame', _goal(5.0, 0.0), 'goal rejected'),
        ('platform does not fit', _goal(0.95, 0.0), 'goal rejected'),
        ('nan', _goal(math.nan, 0.0), 'non-finite'),
        ('inf', _goal(0.0, math.inf), 'non-finite'),
        ('other frame', _goal(0.1, 0.1, frame='platform'), "'platform'"),
        ('not a unit quaternion', _goal(0.1, 0.1, q=(0.0, 0.0, 0.0, 2.0)), 'unit quaternion'),
        ('not planar', _goal(0.1, 0.1, q=(0.7071068, 0.0, 0.0, 0.7071068)), 'non-planar'),
    ]
    controller = loop.procs['pose_controller']
    for label, msg, text in bad:
        t = time.monotonic()
        loop.goal_pub.publish(msg)
        st = wait_status(loop.probe, loop.diag, 'pose_controller: goal',
                         lambda s: s.level == DiagnosticStatus.WARN and text in s.message, 3.0, since=t)
        assert st is not None, (label, controller.output()[-1500:])
        assert controller.running, label
    assert controller.wait_for_output('goal rejected', 1.0)
    values = status_values(wait_status(loop.probe, loop.diag, 'pose_controller: goal', lambda s: True, 2.0))
    assert int(values['rejected']) >= len(bad)
    # the platform stayed at the last good goal, and the next good goal is taken and reached
    assert loop.error() < 2e-3, loop.true_pose()
    loop.send_goal((-0.1, -0.1, 0.0))
    assert loop.converged(), loop.outputs()
    assert loop.audit.violations == []
    no_traceback(*loop.procs.values())


# ---------------------------------------------------------------------------------------------------
# kill and restart, the other nodes running
# ---------------------------------------------------------------------------------------------------

@pytest.mark.timeout(45)
def test_allocator_killed_rig_holds_then_the_restarted_allocator_resumes_the_loop(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    at_kill = loop.true_pose()
    loop.kill('tension_allocator')
    t_kill = time.monotonic()
    # the rig's watchdog (0.5 s) goes to the safe hold and says so
    st = wait_status(loop.probe, loop.diag, 'sim_hardware: watchdog',
                     lambda s: s.level == DiagnosticStatus.WARN and 'safe hold' in s.message, 3.0, since=t_kill)
    assert st is not None
    # the position hold keeps the platform where the allocator left it (3 s after the kill)
    time.sleep(max(0.0, t_kill + 3.0 - time.monotonic()))
    drift, speed = drift_and_peak_speed(loop.pose.messages(since=t_kill), start=at_kill)
    assert drift < 5e-3 and speed < 0.03, (drift, speed)
    assert np.all(loop.tensions() > 0.0)  # still pretensioned: no cable went slack
    assert loop.audit.count_since(t_kill + 0.2) == 0
    loop.start('tension_allocator')
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_kill + 0.2) > 10, START_TIMEOUT), loop.outputs()
    assert loop.converged(), loop.outputs()
    assert loop.procs['sim_hardware'].wait_for_output('leaving the safe hold', 2.0)
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())


@pytest.mark.timeout(45)
def test_pose_controller_killed_and_restarted_takes_a_new_goal(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    loop.kill('pose_controller')
    t_kill = time.monotonic()
    time.sleep(0.5)
    # without wrench commands the allocator sends nothing new (it only answers requests)
    assert loop.audit.count_since(t_kill + 0.2) == 0
    loop.start('pose_controller')
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_kill + 0.5) > 10, START_TIMEOUT), loop.outputs()
    loop.send_goal((-0.15, 0.1, -0.05))
    assert loop.converged(), loop.outputs()
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())
