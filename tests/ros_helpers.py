"""Helpers of the DDS end-to-end tests: the probe plays the rig, audits commands, reads diagnostics.

Shared by ``test_ros_faults_*``, ``test_ros_load`` and ``test_ros_robustness_regressions``:

* :class:`CommandAudit` checks **every** ``actuator_commands`` message on arrival (finite, one value per
  labelled actuator, inside that actuator's limits);
* :class:`Feeder` publishes a message stream at a fixed rate from a background thread;
  :func:`joint_state_msg` / :func:`wrench_msg` build the messages (field by field, so NaN and inf can
  be sent); :data:`BAD_STATES` are malformed ``joint_states`` with the text the log must contain;
* :func:`find_status`, :func:`status_values`, :func:`wait_status` read ``/diagnostics``;
* :class:`FullLoop` (the four nodes on ``lab_4prpr``) and :class:`AllocatorRig` (``tension_allocator``
  fed by the probe) are the scenarios; the ``rig`` fixture of ``conftest.py`` is an AllocatorRig;
* :func:`sigkill`, :func:`no_traceback`, :func:`vm_rss_kib` look at the node processes.
"""
from __future__ import annotations

import math
import signal
import threading
import time
from typing import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros import launcher
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions, qos

ROBOT_NAME = 'lab_4prpr'
ROBOT = load_robot(ROBOT_NAME)
POSE = np.array([0.05, -0.03, 0.05])
START_TIMEOUT = 15.0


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

    NODES = launcher.NODES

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
            values = status_values(status)
            if values.get('state') != 'accepted':
                return False
            goal = [float(v) for v in values.get('last_goal', '[]').strip('[]').split(',') if v.strip()]
            return len(goal) == 3 and np.allclose(goal, self.goal, atol=6e-4)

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
