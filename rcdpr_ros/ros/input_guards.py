r"""Node-side pieces of the input checks: their parameters, diagnostics and the ROS graph queries.

The checks themselves are in the core (:mod:`rcdpr_ros.core.plausibility`,
:mod:`rcdpr_ros.core.limits`); this module holds what the nodes share around them, so that each node
adds a few lines to its callbacks only.
"""
from __future__ import annotations

import math
import time
from typing import Any

from rcdpr_ros.core.limits import LoopTiming, pd_gain_problem
from rcdpr_ros.core.plausibility import JointPlausibility, PlausibilityLimits, PlausibleSample
from rcdpr_ros.ros import conversions
from rcdpr_ros.ros.parameters import ParameterSpec

__all__ = ['plausibility_specs', 'plausibility_limits', 'sample_time', 'PlausibilityReport', 'pose_loop_specs',
           'pose_loop_timing', 'pose_loop_problem', 'slider_target_specs',
           'command_source_specs', 'WriterWatch', 'refuse_sim_time_without_clock', 'SimTimeWatch']


def plausibility_specs() -> list:
    """Parameters of the joint-state plausibility checks (``model_node``, ``tension_allocator``)."""
    d = PlausibilityLimits()
    return [
        ParameterSpec('plausible_cable_speed', d.max_cable_speed, 'Fastest a winch can pay out or reel in (m/s): '
                      'a cable length that moved faster since the last accepted sample rejects the sample, a '
                      'reported cable velocity beyond it is replaced by the differentiated length.',
                      range=(1e-3, 100.0)),
        ParameterSpec('plausible_slider_speed', d.max_slider_speed, 'Fastest a carriage can move (m/s), '
                      'the same checks for the sliders.', range=(1e-3, 100.0)),
        ParameterSpec('velocity_tolerance', d.velocity_tolerance, 'Disagreement (m/s) allowed between a '
                      'reported joint velocity and the differentiated position (plus 50 % of the latter) before '
                      'the differentiated value is used instead.', range=(1e-4, 100.0)),
    ]


def plausibility_limits(p: Any) -> PlausibilityLimits:
    """:class:`PlausibilityLimits` of a parameter snapshot with :func:`plausibility_specs`."""
    return PlausibilityLimits(max_cable_speed=p.plausible_cable_speed, max_slider_speed=p.plausible_slider_speed,
                              velocity_tolerance=p.velocity_tolerance)


def sample_time(stamp: float) -> float:
    """Time of a joint-state sample for differentiation (s): its stamp, or the arrival time (monotonic
    clock) for a driver that does not stamp (``stamp == 0``)."""
    return stamp if stamp > 0.0 else time.monotonic()


class PlausibilityReport:
    """What the plausibility checks of one node found, for ``/diagnostics`` and the log.

    Parameters
    ----------
    checker : JointPlausibility
    status_name : str
        ``'<node>: joint_states'``.
    hardware_id : str
    recent_s : float
        How long (s) after the last substitution or rejection the status stays WARN.
    """

    def __init__(self, checker: JointPlausibility, status_name: str, hardware_id: str, recent_s: float = 5.0):
        self.checker = checker
        self.status_name = status_name
        self.hardware_id = hardware_id
        self.recent_s = recent_s
        self.last_problem = ''
        self.last_rejection = ''
        self.measured = True
        self._last_problem_time = -math.inf
        self._last_rejection_time = -math.inf

    def sample(self, sample: PlausibleSample) -> str:
        """Record a checked sample; the new problem text to log ('' if none)."""
        self.measured = sample.measured
        if sample.problems:
            self.last_problem = '; '.join(sample.problems)
            self._last_problem_time = time.monotonic()
            return self.last_problem
        return ''

    def rejected(self, reason: str) -> None:
        """Record that a sample was rejected for ``reason`` (reported as a recent rejection)."""
        self.last_rejection = reason
        self._last_rejection_time = time.monotonic()

    def status(self) -> Any:
        """The ``<node>: joint_states`` diagnostic status."""
        now = time.monotonic()
        notes, level = [], 'OK'
        if now - self._last_rejection_time < self.recent_s:
            level = 'WARN'
            notes.append(f'implausible sample rejected: {self.last_rejection}')
        if now - self._last_problem_time < self.recent_s:
            level = 'WARN'
            notes.append(f'implausible velocity: {self.last_problem}')
        if not self.measured:
            notes.append('velocity not measured (velocity: []): twist from differentiated positions')
        message = '; '.join(notes) or 'plausible'
        values = {'velocity_measured': self.measured, 'substituted_velocities': self.checker.substitutions,
                  'rejected_samples': self.checker.rejections, 'last_problem': self.last_problem,
                  'last_rejection': self.last_rejection}
        return conversions.diagnostic_status(self.status_name, level, message, values, hardware_id=self.hardware_id)


# ----- pose controller: limits derived from the robot ----------------------------------------------------

def pose_loop_specs() -> list:
    """Parameters of ``pose_controller`` that set its robot-derived limits."""
    return [
        ParameterSpec('sample_period_s', 0.01, "Period (s) of the driver's joint_states (and so of the pose "
                      'estimates): the control period is the longer of this and 1/rate_hz. Used for the '
                      'stability bound of kp, kd.', range=(1e-4, 1.0), read_only=True),
        ParameterSpec('loop_delay_s', 0.01, 'Time (s) from a joint-state sample to its command acting on the rig '
                      '(transport, computation, the driver cycle), for the stability bound.', range=(0.0, 1.0),
                      read_only=True),
        ParameterSpec('actuator_lag_s', 0.02, 'Time constant (s) of the winch tension loop, for the stability '
                      'bound (sim_hardware: winch_time_constant_s).', range=(0.0, 1.0), read_only=True),
        ParameterSpec('gain_margin', 2.0, 'kp, kd are accepted only if the sampled PD loop stays stable with '
                      'both multiplied by this.', range=(1.0, 10.0), read_only=True),
        ParameterSpec('goal_rate_hz', 10.0, 'Largest rate (Hz) at which goals are planned; faster goals wait, the '
                      'newest wins, so a flood of goals cannot starve the commands.', range=(0.1, 1000.0),
                      read_only=True),
    ]


def pose_loop_timing(p: Any) -> LoopTiming:
    """:class:`~rcdpr_ros.core.limits.LoopTiming` of a ``pose_controller`` parameter snapshot."""
    return LoopTiming(period=max(1.0 / p.rate_hz, p.sample_period_s), delay=p.loop_delay_s,
                      actuator_lag=p.actuator_lag_s)


def pose_loop_problem(robot: Any, p: Any) -> str | None:
    """Why ``pose_controller`` parameters are not safe in closed loop on ``robot``, or ``None``: gains
    outside the robot's stability bound. (The ``paper`` formulation is refused by the ``formulation``
    parameter itself: :func:`~rcdpr_ros.ros.robot_parameters.formulation_spec` with ``closed_loop``.)"""
    return pd_gain_problem(robot, p.kp, p.kd, pose_loop_timing(p), p.gain_margin)


# ----- tension_allocator: slider targets -----------------------------------------------------------------

def slider_target_specs() -> list:
    """Parameters of ``tension_allocator`` that limit ``slider_targets``."""
    return [
        ParameterSpec('slider_min_separation', 0.05, 'Least distance (m) kept between two carriages of one rail '
                      'line: slider_targets that would bring them closer (or through each other) are refused.',
                      range=(0.0, 10.0)),
    ]


# ----- one command source ------------------------------------------------------------------------------

def command_source_specs() -> list:
    """``command_sources``: the nodes allowed to write a node's command topic."""
    return [
        ParameterSpec('command_sources', [], 'Nodes allowed to publish the command topic (actuator_commands on '
                      'sim_hardware, wrench_command on tension_allocator), fully qualified (/ns/name) or bare '
                      'names; []: any one node. With another writer on the topic every command is refused (a '
                      'message does not say who sent it) and the rig holds; /diagnostics names the writers.',
                      type='string_array',
                      validator=lambda v: None if all(n.strip() for n in v) else 'names must not be empty'),
    ]


#: Node name the ROS graph gives an endpoint whose participant is not discovered yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


class WriterWatch:
    """The writers of a command topic, from the ROS graph, checked every ``period`` s.

    Writers whose QoS cannot reach the node's reliable subscription (a best-effort publisher) are
    reported, not counted as sources: their messages never arrive. An endpoint whose node is not
    discovered yet (the graph names it ``_NODE_NAME_UNKNOWN_`` for a moment) is left to the next poll.

    Parameters
    ----------
    node : rclpy.node.Node
    topic : str
        Name as the node subscribes it (resolved with the node's namespace and remappings).
    period : float
        Seconds between two graph queries.
    """

    def __init__(self, node: Any, topic: str, period: float = 0.2):
        self.node = node
        self.topic = node.resolve_topic_name(topic)
        self.period = period
        self.allowed: tuple = ()
        self.writers: tuple = ()
        self.incompatible: tuple = ()
        self.problem = ''
        self.refused = 0
        self._next = -math.inf

    def poll(self, now: float | None = None) -> bool:
        """Query the graph if ``period`` has passed; whether the verdict changed."""
        from rclpy.qos import ReliabilityPolicy
        from rcdpr_ros.core.limits import command_writers_problem
        now = time.monotonic() if now is None else now
        if now < self._next:
            return False
        self._next = now + self.period
        writers, incompatible = [], []
        for info in self.node.get_publishers_info_by_topic(self.topic):
            if info.node_name == UNKNOWN_NODE:
                continue    # an endpoint discovered before its node's name: named on a later poll
            ns = info.node_namespace.rstrip('/')
            name = f'{ns}/{info.node_name}'
            (incompatible if info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT else writers).append(name)
        problem = command_writers_problem(self.topic, writers, self.allowed) or ''
        changed = problem != self.problem or tuple(sorted(incompatible)) != self.incompatible
        self.writers, self.incompatible, self.problem = tuple(sorted(writers)), tuple(sorted(incompatible)), problem
        if changed:
            if problem:
                self.node.get_logger().error(f'{problem}: commands refused, the rig holds')
            elif self.incompatible:
                self.node.get_logger().error(self._incompatible_text())
            else:
                self.node.get_logger().info(f'{self.topic}: one command source ({", ".join(self.writers) or "none"})')
        return changed

    def invalidate(self) -> None:
        """Query the graph again on the next :meth:`poll` (e.g. ``command_sources`` changed)."""
        self._next = -math.inf

    @property
    def blocked(self) -> bool:
        """Commands on the topic must be refused now."""
        return bool(self.problem)

    def _incompatible_text(self) -> str:
        return (f'{self.topic}: best-effort publisher(s) {", ".join(self.incompatible)} cannot reach this reliable '
                f'subscription (incompatible QoS): their commands are never received')

    def status(self, status_name: str, hardware_id: str) -> Any:
        """Diagnostic status: ERROR while blocked or with an incompatible writer, else OK."""
        values = {'topic': self.topic, 'writers': list(self.writers), 'incompatible_writers': list(self.incompatible),
                  'command_sources': list(self.allowed), 'refused_commands': self.refused}
        if self.problem:
            return conversions.diagnostic_status(status_name, 'ERROR', f'{self.problem}: commands refused, holding',
                                                 values, hardware_id=hardware_id)
        if self.incompatible:
            return conversions.diagnostic_status(status_name, 'ERROR', self._incompatible_text(), values,
                                                 hardware_id=hardware_id)
        text = f'one command source: {self.writers[0]}' if self.writers else 'no command source yet'
        return conversions.diagnostic_status(status_name, 'OK', text, values, hardware_id=hardware_id)


# ----- use_sim_time without a clock ------------------------------------------------------------------------

def refuse_sim_time_without_clock(node: Any) -> None:
    """Refuse ``use_sim_time: true`` at run time while nothing publishes ``/clock``.

    Without a clock the node's time stands at 0: every joint-state stamp then looks stale and the node
    stops commanding and stamps its diagnostics at 0, which looks like silence. The update is refused
    with that reason (start-up overrides are the launcher's business and are not affected).
    """
    from rcl_interfaces.msg import SetParametersResult

    def check(parameters: Any) -> Any:
        for p in parameters:
            if p.name == 'use_sim_time' and p.value is True and not node.get_publishers_info_by_topic('/clock'):
                return SetParametersResult(successful=False, reason=(
                    "parameter 'use_sim_time' = True rejected: nothing publishes /clock, so the node's time "
                    'would stand still and every joint_states sample would look stale; start the clock first'))
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(check)


class SimTimeWatch:
    """Say it when a node started with ``use_sim_time: true`` gets no ``/clock``.

    A start-up override (a launch argument, ``-p use_sim_time:=true``) cannot be refused like a
    run-time update: the node has that clock from its first line. Without ``/clock`` its time stands at
    0: its ROS timers never fire (no diagnostics), every joint-state stamp looks stale and it commands
    nothing. The rig then holds, which is safe, but the silence names no cause. This watch runs on the
    steady clock, so it fires without ``/clock``: every ``period_s`` it publishes ``'<node>: clock'``
    ERROR on ``/diagnostics`` (stamped with the system time) and logs it, until the node's time moves;
    then it says OK once and stops. A node with ``use_sim_time: false`` gets no watch.

    Parameters
    ----------
    node : rclpy.node.Node
    node_name : str
        Prefix of the status name.
    hardware_id : str
        The robot name.
    period_s : float
        Check and report period (s, steady clock).
    """

    def __init__(self, node: Any, node_name: str, hardware_id: str = '', period_s: float = 1.0):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        from . import qos
        self.node = node
        self.status_name = f'{node_name}: clock'
        self.hardware_id = hardware_id
        self.waiting = bool(node.get_parameter('use_sim_time').value)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._system = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._pub = self._timer = None
        if self.waiting:
            self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', qos.diagnostics())
            self._timer = node.create_timer(period_s, self.check, clock=self._steady)

    def check(self) -> None:
        """One check: ERROR while the node's time stands at 0, then OK once and the timer stops."""
        if not self.waiting:
            return
        now_ns = self.node.get_clock().now().nanoseconds
        clocks = len(self.node.get_publishers_info_by_topic('/clock'))
        if now_ns == 0:
            text = ('use_sim_time is true and no /clock has arrived (' + (f'{clocks} publisher(s) of /clock, silent'
                    if clocks else 'nothing publishes /clock') + '): time stands at 0, every joint_states sample '
                    'looks stale and the node commands nothing; start the clock or set use_sim_time false')
            self.node.get_logger().error(text, throttle_duration_sec=5.0, throttle_time_source_type=self._steady)
            self._publish('ERROR', text, clocks)
            return
        self.waiting = False
        self._publish('OK', f'use_sim_time: /clock running ({now_ns * 1e-9:.3f} s)', clocks)
        self._timer.cancel()

    def _publish(self, level: str, text: str, clocks: int) -> None:
        st = conversions.diagnostic_status(self.status_name, level, text, {'use_sim_time': True, 'clock_publishers':
                                                                           clocks}, hardware_id=self.hardware_id)
        self._pub.publish(conversions.diagnostic_array([st], stamp=self._system.now().to_msg()))
