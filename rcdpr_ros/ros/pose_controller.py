r"""``pose_controller``: PD pose control with feed-forward and slider reconfiguration.

Subscribes

* ``goal_pose`` (``geometry_msgs/PoseStamped``, frame ``world`` or ``''``, reliable keep-last-1): a
  new goal. It is rejected, with the reason logged and on ``/diagnostics`` (``pose_controller: goal``),
  when it is in another frame, when the platform does not fit inside the frame at that pose, or when
  no placement of the active sliders makes it wrench-feasible;
* ``platform_pose_estimate`` / ``platform_twist_estimate`` (sensor data, from ``model_node``);
* ``joint_states`` (sensor data): the slider coordinates for the capacity margin and the planner;
* ``aws_summary`` (transient local, from ``model_node``): reported in the diagnostics only (the
  decisions use the core at the goal pose).

On every pose estimate (``trigger: estimate``, the default: the least delay; at most ``rate_hz``) or
every ``1 / rate_hz`` s (``trigger: timer``) it publishes ``wrench_command``
(``geometry_msgs/WrenchStamped``, frame ``world``, stamped with the estimate's stamp, i.e. the
time of the joint-state sample the command is based on):
``M a_r + C v_r - m g + Kp (q_r - q) + Kd (v_r - v) (+ integral)`` along a minimum-jerk
reference to the goal, with the feedback part scaled down so the total stays inside the available
wrench set at the current configuration (``aws_usage``). When the capacity margin at the goal with
the current sliders is below ``margin_threshold`` the reconfiguration planner (least travel to
``margin_target``, active sliders only) chooses new slider coordinates; their reference, in step
with the pose reference, goes out on ``slider_targets`` (``sensor_msgs/JointState``, names = active
sliders, position = reference (m), velocity = its rate (m/s), reliable keep-last-1) for
``tension_allocator``.

A spatial robot (``dof: 6``): SE(3) pose control with gravity compensation
(:class:`rcdpr_ros.core.spatial_pose_control.SpatialPoseControlLoop`) on full poses and six-field wrenches;
the 3-vector gains map onto six axes (``msg_docs/spatial.md``).

Before the first goal the controller holds the first estimated pose. Without a fresh estimate for
``estimate_timeout_s`` it stops publishing (the allocator then stops too and the driver holds).
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.errors import ConfigError, RcdprError
from rcdpr_ros.core.limits import RateGate
from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings, PoseGains
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.core.spatial_pose_control import SPATIAL_GAINS, SpatialPoseControlLoop
from rcdpr_ros.ros import conversions, hot_path, input_guards, qos
from rcdpr_ros.ros.node_main import run_node
from rcdpr_ros.ros.parameters import ParameterSpec, one_of
from rcdpr_ros.ros.robot_node import SliderStatusLink, set_up_robot_node
from rcdpr_ros.ros.robot_parameters import (formulation_spec, required_wrench_box_spec, required_wrench_set,
                                            slider_status_spec)

NODE_NAME = 'pose_controller'


def _three(v: tuple) -> str | None:
    return None if len(v) == 3 else f'expected 3 values (x, y, phi), got {len(v)}'


def parameter_specs(robot) -> list:
    """Parameters of ``pose_controller`` besides ``robot`` (a spatial robot's default gains:
    :data:`~rcdpr_ros.core.spatial_pose_control.SPATIAL_GAINS`)."""
    gains = ({k: list(v) for k, v in SPATIAL_GAINS.items()} if is_spatial(robot)
             else {'kp': [50.0, 50.0, 1.5], 'kd': [18.0, 18.0, 0.45]})
    return [
        formulation_spec(closed_loop=True, robot=robot),
        slider_status_spec(robot),
        required_wrench_box_spec(),
        ParameterSpec('rate_hz', 100.0, 'Rate (Hz) of wrench_command with trigger timer; the largest rate with '
                      'trigger estimate.', range=(1.0, 2000.0), read_only=True),
        ParameterSpec('trigger', 'estimate', 'When to compute a command: estimate (on each platform_pose_estimate, '
                      'the least delay) or timer (every 1/rate_hz s).', read_only=True,
                      validator=one_of('estimate', 'timer')),
        ParameterSpec('kp', gains['kp'], 'Stiffness (N/m, N/m, N m/rad) of the PD law.', range=(0.0, 1e6),
                      validator=_three),
        ParameterSpec('kd', gains['kd'], 'Damping (N s/m, N s/m, N m s/rad) of the PD law.',
                      range=(0.0, 1e5), validator=_three),
        ParameterSpec('ki', [0.0, 0.0, 0.0], 'Integral gains (N/(m s), N/(m s), N m/(rad s)); 0 disables.',
                      range=(0.0, 1e6), validator=_three),
        ParameterSpec('integral_limit', [5.0, 5.0, 0.2], 'Largest integral term (N, N, N m).', range=(0.0, 1e6),
                      validator=_three),
        ParameterSpec('max_speed', [0.25, 0.25, 0.5], 'Peak speed of the reference (m/s, m/s, rad/s).',
                      range=(1e-4, 100.0), validator=_three),
        ParameterSpec('min_duration', 0.5, 'Shortest reference move (s).', range=(0.0, 600.0)),
        ParameterSpec('slider_speed', 0.15, 'Peak speed of a slider reference move (m/s).', range=(1e-4, 10.0)),
        ParameterSpec('aws_usage', 0.8, 'Fraction of the available wrench set (scaled about its centre) the '
                      'command may use; the feedback is scaled down to stay inside.', range=(0.01, 1.0)),
        ParameterSpec('margin_threshold', 2.0, 'Capacity margin at the goal (current sliders) below which the '
                      'sliders are re-planned (units of the wrench space, platform frame).', range=(-1e6, 1e6)),
        ParameterSpec('margin_target', 4.0, 'Margin the reconfiguration planner aims for (least slider travel), '
                      '>= margin_threshold.', range=(-1e6, 1e6)),
        ParameterSpec('planner_budget', 1000, 'Capacity-margin evaluations of one slider plan.', range=(10, 100000)),
        ParameterSpec('min_gap', 0.1, 'Least gap (m) between sliders sharing a rail in a plan.', range=(0.0, 10.0)),
        ParameterSpec('estimate_timeout_s', 0.2, 'Stop publishing when the pose estimate is older than this (s).',
                      range=(0.005, 60.0)),
        ParameterSpec('diagnostics_period_s', 0.5, 'Period (s) of /diagnostics.', range=(0.05, 60.0)),
        *input_guards.pose_loop_specs(),
    ]


def _cross_check(snap) -> str | None:
    if snap.margin_target < snap.margin_threshold:
        return f'margin_target {snap.margin_target:g} < margin_threshold {snap.margin_threshold:g}'
    return None


def cross_check_for(robot):
    """The cross check of the node's table: :func:`_cross_check`, then the limits derived from ``robot``
    (PD stability of the sampled loop, no ``paper`` formulation in the loop)."""
    return lambda snap: _cross_check(snap) or input_guards.pose_loop_problem(robot, snap)


class PoseController(Node):
    """The pose controller node (see the module docstring)."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **hot_path.without_type_description_service(kwargs))
        self._log = hot_path.ThrottledLogger(self.get_logger())
        base = set_up_robot_node(self, NODE_NAME, parameter_specs, cross_check_for=cross_check_for,
                                 listener=self._on_parameters).base
        p = self.params.snapshot
        # a spatial robot (self.spatial): SE(3) pose control, full poses and twists, six-field wrenches
        # (same topics, checks and diagnostics otherwise)
        loop = SpatialPoseControlLoop if self.spatial else PoseControlLoop
        self.loop = loop(self.model.robot, self._settings(p))
        self._pose_from_msg = conversions.pose6_from_msg if self.spatial else conversions.pose_from_msg
        self._twist_from_msg = conversions.twist6_from_msg if self.spatial else conversions.twist_from_msg
        self._wrench_to_msg = conversions.wrench6_to_msg if self.spatial else conversions.wrench_to_msg
        self._settings_dirty = False

        self.pose: np.ndarray | None = None
        self._joint_msg = None
        self.twist = np.zeros(6 if self.spatial else 3)
        self.sliders: np.ndarray | None = None
        self.estimate_time = -math.inf
        self.estimate_stamp = None
        self._last_command_time = -math.inf
        self._next_command_time = -math.inf
        self.aws: dict = {}
        self.last_output = None
        self.goals_received = self.goals_rejected = 0
        self.last_goal_message = ''
        self.last_goal_level = 'OK'
        self.last_goal_state = 'none'       # none | queued | accepted | rejected (the goal status' 'state')
        self.last_goal: np.ndarray | None = None
        self.pending_goal: np.ndarray | None = None
        self.goal_gate = RateGate(1.0 / p.goal_rate_hz)      # a flood of goals cannot starve the commands
        self.goals_coalesced = 0
        self.cycles = self.skipped = 0
        self.min_scale_window = 1.0
        self._published_targets: np.ndarray | None = None
        self._targets_time = -math.inf
        self._last_diag = -math.inf

        overrides = QoSOverridingOptions.with_default_policies()
        quiet_pub, quiet_sub = hot_path.quiet_publisher(), hot_path.quiet_subscription()
        self.wrench_pub = self.create_publisher(WrenchStamped, 'wrench_command', qos.commands(),
                                                qos_overriding_options=overrides, event_callbacks=quiet_pub)
        self.targets_pub = self.create_publisher(JointState, 'slider_targets', qos.commands(),
                                                 qos_overriding_options=overrides)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.diagnostics())
        self.goal_sub = self.create_subscription(PoseStamped, 'goal_pose',
                                                 self.guard.wrap(self._on_goal, 'goal_pose'), qos.commands(),
                                                 qos_overriding_options=overrides)
        self.pose_sub = self.create_subscription(PoseStamped, 'platform_pose_estimate',
                                                 self.guard.wrap(self._on_pose, 'platform_pose_estimate'),
                                                 qos.sensor_data(), qos_overriding_options=overrides,
                                                 event_callbacks=quiet_sub)
        self.twist_sub = self.create_subscription(TwistStamped, 'platform_twist_estimate',
                                                  self.guard.wrap(self._on_twist, 'platform_twist_estimate'),
                                                  qos.sensor_data(), qos_overriding_options=overrides,
                                                  event_callbacks=quiet_sub)
        self.joint_sub = self.create_subscription(JointState, 'joint_states',
                                                  self.guard.wrap(self._on_joint_state, 'joint_states'),
                                                  qos.sensor_data(), qos_overriding_options=overrides,
                                                  event_callbacks=quiet_sub)
        self.aws_sub = self.create_subscription(Float64MultiArray, 'aws_summary',
                                                self.guard.wrap(self._on_aws, 'aws_summary'), qos.latched(),
                                                qos_overriding_options=overrides)
        self.timer = self.create_timer(1.0 / p.rate_hz if p.trigger == 'timer' else 0.1,
                                       self.guard.wrap(self._on_timer, 'timer'))
        self.link = SliderStatusLink(self, self.setup)
        input_guards.refuse_sim_time_without_clock(self)
        self.get_logger().info(f'controlling {base.name} at {p.rate_hz:g} Hz (kp {list(p.kp)}, kd {list(p.kd)})')

    # ----- parameters ------------------------------------------------------------------------------
    @staticmethod
    def _settings(p) -> PoseControlSettings:
        gains = PoseGains(kp=p.kp, kd=p.kd, ki=p.ki, integral_limit=p.integral_limit)
        return PoseControlSettings(gains=gains, formulation=p.formulation, max_speed=p.max_speed,
                                   min_duration=p.min_duration, slider_speed=p.slider_speed, aws_usage=p.aws_usage,
                                   margin_threshold=p.margin_threshold, margin_target=p.margin_target,
                                   required=required_wrench_set(p.required_wrench_box),
                                   planner_budget=p.planner_budget, min_gap=p.min_gap)

    def _on_parameters(self, snapshot, changes) -> None:
        # (the set-up's listener already recorded a slider_status change in self.model)
        if 'slider_status' in changes:
            self.link.changed(changes['slider_status'])
        if changes.keys() - {'slider_status', 'estimate_timeout_s', 'diagnostics_period_s'}:
            self._settings_dirty = True

    def _apply_pending(self) -> None:
        robot = self.model.take()
        if robot is not None:
            self.loop.set_robot(robot)
            self.get_logger().info(f'slider_status {list(robot.slider_status)}: model switched')
            self._published_targets = None
        if self._settings_dirty:
            self._settings_dirty = False
            try:
                self.loop.set_settings(self._settings(self.params.snapshot))
            except ConfigError as exc:  # pragma: no cover - validators catch it first
                self.get_logger().error(f'parameters not applied: {exc}')

    # ----- inputs ----------------------------------------------------------------------------------
    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            self.pose, _ = self._pose_from_msg(msg)
        except RcdprError as exc:
            self._log.warning(f'platform_pose_estimate rejected: {exc}', 1.0)
            return
        self.estimate_time = time.monotonic()
        self.estimate_stamp = msg.header.stamp
        p = self.params.snapshot
        if p.trigger == 'estimate' and self.estimate_time >= self._next_command_time:
            # at most rate_hz on average, tolerant to jitter: the schedule advances by one period
            period = 1.0 / p.rate_hz
            self._next_command_time = max(self._next_command_time + period, self.estimate_time - period)
            self._on_cycle()

    def _on_timer(self) -> None:
        if self.params.snapshot.trigger == 'timer':
            self._on_cycle()
        else:
            now = time.monotonic()
            if now - self.estimate_time > self.params.snapshot.estimate_timeout_s:
                self.skipped += 1
            self._maybe_diagnostics(now)

    def _on_twist(self, msg: TwistStamped) -> None:
        try:
            self.twist, _ = self._twist_from_msg(msg)
        except RcdprError as exc:
            self._log.warning(f'platform_twist_estimate rejected: {exc}', 1.0)

    def _on_joint_state(self, msg: JointState) -> None:
        self._joint_msg = msg     # converted when a cycle needs the sliders (a flood stays cheap)

    def _update_sliders(self) -> None:
        msg, self._joint_msg = self._joint_msg, None
        if msg is None:
            return
        robot = self.model.robot
        try:
            js = conversions.joint_state_to_arrays(msg, robot.joint_names, allow_extra=True)
        except RcdprError as exc:
            self._log.warning(f'joint_states rejected: {exc}', 1.0)
            return
        self.sliders = js.select(robot.slider_names).positions

    def _on_aws(self, msg: Float64MultiArray) -> None:
        try:
            self.aws = conversions.aws_summary_from_msg(msg)
        except RcdprError as exc:
            self._log.warning(f'aws_summary rejected: {exc}', 5.0)

    def _on_goal(self, msg: PoseStamped) -> None:
        self.goals_received += 1
        try:
            if msg.header.frame_id not in ('world', ''):
                raise conversions.ConversionError('PoseStamped.header.frame_id',
                                                  f"goals must be in 'world', got {msg.header.frame_id!r}")
            goal, _ = self._pose_from_msg(msg)
        except RcdprError as exc:
            self._reject(f'goal rejected: {exc}')
            return
        self._update_sliders()
        if self.pose is None or self.sliders is None:
            self.pending_goal = goal
            self.last_goal_message = 'goal queued: waiting for the pose estimate and joint_states'
            self.last_goal_level, self.last_goal_state, self.last_goal = 'OK', 'queued', goal
            return
        if not self.goal_gate.take(time.monotonic()):
            # faster than goal_rate_hz: the newest goal waits for the next free slot (the others are dropped)
            self.goals_coalesced += self.pending_goal is not None
            self.pending_goal = goal
            return
        self.goals_coalesced += self.pending_goal is not None     # (an older waiting goal is superseded)
        self.pending_goal = None
        self._start_goal(goal)

    def _start_goal(self, goal: np.ndarray) -> None:
        self._apply_pending()
        try:
            decision = self.loop.set_goal(goal, self.pose, self.sliders, time.monotonic())
        except RcdprError as exc:
            self._reject(f'goal rejected: {exc}')
            return
        if not decision.accepted:
            self._reject(f'goal rejected: {decision.reason}')
            return
        self.last_goal_level, self.last_goal_state, self.last_goal = 'OK', 'accepted', goal
        where = ', '.join(f'{v:.3f}' for v in goal)      # (x, y, phi) or (x, y, z, rx, ry, rz)
        self.last_goal_message = (f'goal ({where}) accepted: {decision.reason}; '
                                  f'{decision.duration:.2f} s move, path margin {decision.path_margin:.3g}')
        self.get_logger().info(self.last_goal_message)
        self._last_diag = -math.inf

    def _reject(self, reason: str) -> None:
        self.goals_rejected += 1
        self.last_goal_level, self.last_goal_state = 'WARN', 'rejected'
        self.last_goal_message = reason
        self.get_logger().warning(reason)
        self._last_diag = -math.inf

    # ----- cycle -----------------------------------------------------------------------------------
    def _on_cycle(self) -> None:
        now = time.monotonic()
        self._apply_pending()
        self._update_sliders()
        p = self.params.snapshot
        if self.pose is None or self.sliders is None or now - self.estimate_time > p.estimate_timeout_s:
            self.loop.skip(now)
            self.skipped += 1
            self._maybe_diagnostics(now)
            return
        if self.pending_goal is not None and self.goal_gate.take(now):
            goal, self.pending_goal = self.pending_goal, None
            self._start_goal(goal)
        if not self.loop.active:
            self.loop.hold(self.pose, self.sliders, now)
        try:
            out = self.loop.step(self.pose, self.twist, self.sliders, now)
        except RcdprError as exc:
            self.skipped += 1
            self._log.warning(f'control step failed: {exc}', 1.0)
            self._maybe_diagnostics(now)
            return
        # stamped with the measurement the command is based on: receivers can measure the loop delay
        stamp = self.estimate_stamp if self.estimate_stamp is not None else self.get_clock().now().to_msg()
        self.wrench_pub.publish(self._wrench_to_msg(out.wrench, 'world', stamp=stamp))
        self._last_command_time = now
        self._publish_targets(out.slider_targets, out.slider_velocities, now)
        self.last_output = out
        self.cycles += 1
        self.min_scale_window = min(self.min_scale_window, out.scale)
        self._maybe_diagnostics(now)

    def _publish_targets(self, targets: np.ndarray, velocities: np.ndarray, now: float) -> None:
        robot = self.model.robot
        act = list(robot.active_sliders)
        if not act:
            return
        t = targets[act]
        changed = self._published_targets is None or self._published_targets.shape != t.shape or \
            bool(np.max(np.abs(self._published_targets - t)) > 1e-6)
        if changed or now - self._targets_time > 1.0:
            names = [robot.slider_names[j] for j in act]
            self.targets_pub.publish(conversions.joint_state_from_arrays(
                names, t, velocities[act], stamp=self.get_clock().now().to_msg()))
            self._published_targets = t
            self._targets_time = now

    # ----- diagnostics -----------------------------------------------------------------------------
    def diagnostic_statuses(self, now: float) -> list:
        """The diagnostic statuses of the controller: control (cycles, estimate age, feedback scale) and goal."""
        hw = self.model.robot.name
        age = now - self.estimate_time
        values = {'cycles': self.cycles, 'skipped': self.skipped, 'estimate_age_s': age,
                  'min_feedback_scale': self.min_scale_window,
                  'slider_status': list(self.model.robot.slider_status)}
        out = self.last_output
        if out is not None:
            values.update({'wrench': out.wrench, 'error': out.error, 'reference': out.reference.pose,
                           'reference_done': out.reference.done, 'integral': self.loop.integral})
        if self.aws:
            values['aws_capacity_margin'] = self.aws['capacity_margin']
        if self.pose is None:
            level, message = 'WARN', 'waiting for platform_pose_estimate'
        elif age > self.params.snapshot.estimate_timeout_s:
            level, message = 'WARN', f'not commanding: pose estimate {age:.2f} s old'
        elif self.min_scale_window < 1.0:
            level, message = 'OK', f'feedback scaled to {self.min_scale_window:.2f} to stay in the available wrench set'
        else:
            level, message = 'OK', 'tracking'
        d = self.loop.decision
        goal_values = {'received': self.goals_received, 'rejected': self.goals_rejected,
                       'coalesced': self.goals_coalesced, 'message': self.last_goal_message,
                       'state': self.last_goal_state,
                       'last_goal': self.last_goal if self.last_goal is not None else []}
        if d is not None:
            goal_values.update({'goal': d.goal, 'reconfigure': d.reconfigure, 'strategy': d.strategy,
                                'margin_current': d.margin_current, 'margin_planned': d.margin_planned,
                                'path_margin': d.path_margin, 'duration_s': d.duration,
                                'slider_goal': d.slider_goal if d.slider_goal is not None else []})
        return [conversions.diagnostic_status(f'{NODE_NAME}: control', level, message, values, hardware_id=hw),
                conversions.diagnostic_status(f'{NODE_NAME}: goal', self.last_goal_level,
                                              self.last_goal_message or 'no goal yet', goal_values, hardware_id=hw)]

    def _maybe_diagnostics(self, now: float) -> None:
        if now - self._last_diag < self.params.snapshot.diagnostics_period_s:
            return
        self._last_diag = now
        self.diag_pub.publish(conversions.diagnostic_array(self.diagnostic_statuses(now) + [self.guard.status()],
                                                           stamp=self.get_clock().now().to_msg()))
        self.min_scale_window = 1.0


def main(args: list | None = None) -> int:
    """Entry point of ``pose_controller`` (console script and ``python -m rcdpr_ros.ros.pose_controller``)."""
    return run_node(PoseController, args)


if __name__ == '__main__':
    sys.exit(main())
