r"""``sim_hardware``: the simulated r-CDPR rig behind the same topics as a real driver.

It integrates :class:`rcdpr_ros.core.sim.RigSimulator` at ``rate_hz`` (fixed steps, caught up to the
wall clock on each ``publish_rate_hz`` cycle) and

* publishes ``joint_states`` (``sensor_msgs/JointState``, sensor-data QoS): every slider, then every
  cable (``robot.joint_names``); positions in m, velocities in m/s, efforts in N (measured slider
  force, cable tension);
* publishes ``platform_pose`` (``geometry_msgs/PoseStamped``, sensor-data QoS): ground-truth pose in
  ``frame_id`` (``world``);
* publishes ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): watchdog, command rejections,
  saturation, model;
* subscribes ``actuator_commands`` (``std_msgs/Float64MultiArray``, reliable keep-last-1): cable
  tensions then active slider forces in ``robot.actuator_names`` order (N). Malformed commands are
  rejected (throttled warning, diagnostic) and the last good one stays in force;
* goes to the safe hold (hold tension, sliders braked) after ``command_timeout_s`` without a good
  command, and leaves it on the next good command;
* accepts one command source: with a second writer on ``actuator_commands`` in the ROS graph (or one
  not in ``command_sources``) it holds at once and refuses every command, ERROR on ``/diagnostics``
  (``sim_hardware: command source``) naming the writers.

Changing ``slider_status`` at run time switches the model on the next cycle; ``actuator_names``
(read-only, owned by the node) then lists the new command order. See ``msg_docs/`` for the contract.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.errors import ConfigError, GeometryError, InputError
from rcdpr_ros.core.robot import STATUSES, Robot, load_robot
from rcdpr_ros.core.sim import RigSimulator, SimParameters
from rcdpr_ros.ros import conversions, input_guards, qos
from rcdpr_ros.ros.callback_guard import CallbackGuard
from rcdpr_ros.ros.node_main import run_node
from rcdpr_ros.ros.parameters import ParameterSpec, ParameterTable, declare_parameters, frame_id_ok

NODE_NAME = 'sim_hardware'
#: Largest wall-clock gap (s) one cycle catches up; a longer stall is dropped, not simulated.
MAX_CATCH_UP_S = 0.1


def _robot_spec() -> ParameterSpec:
    return ParameterSpec('robot', 'lab_4prpr', 'Robot description: a bundled name (lab_4prpr, paper_4prpr, '
                         'paper_3rpr_1prpr, paper_4rpr) or a path to a robot YAML file.', read_only=True,
                         validator=lambda v: None if v.strip() else 'must not be empty')


def parameter_specs(robot: Robot) -> list:
    """The parameters of ``sim_hardware`` besides ``robot`` (defaults depend on the robot)."""
    k = robot.n_sliders

    def status_ok(value: tuple) -> str | None:
        try:
            robot.with_slider_status(list(value))
        except ConfigError as exc:
            return str(exc)
        return None

    def sliders_ok(value: tuple) -> str | None:
        if len(value) not in (0, k):
            return f'expected {k} slider positions (m) or [] for home, got {len(value)}'
        for name, s, lo, hi in zip(robot.slider_names, value, robot.slider_travel_min, robot.slider_travel_max):
            if not lo <= s <= hi:
                return f'{name} = {s} m is outside its travel [{lo}, {hi}]'
        return None

    return [
        ParameterSpec('rate_hz', 1000.0, 'Physics integration rate (Hz): fixed step 1/rate_hz.',
                      range=(10.0, 10000.0), read_only=True),
        ParameterSpec('publish_rate_hz', 100.0, 'Rate (Hz) of joint_states and platform_pose; the physics '
                      'catches up to the wall clock on each cycle.', range=(1.0, 1000.0), read_only=True),
        ParameterSpec('command_timeout_s', 0.5, 'Watchdog: without a good command for this long (s) the rig '
                      'goes to the safe hold.', range=(0.001, 60.0)),
        ParameterSpec('hold_tension', -1.0, 'Cable tension (N) of the safe hold, clamped to each cable\'s '
                      'limits; negative: T_min + 10 % of (T_max - T_min).', range=(-1.0, 1e6)),
        ParameterSpec('winch_time_constant_s', 0.02, 'First-order time constant (s) of the winch tension '
                      'loop; 0: no lag.', range=(0.0, 10.0)),
        ParameterSpec('winch_rate_limit', 0.0, 'Largest winch tension rate (N/s); 0: 10 T_max per second.',
                      range=(0.0, 1e9)),
        ParameterSpec('initial_pose', [0.0, 0.0, 0.0], 'Initial platform pose (x m, y m, phi rad), world frame.',
                      read_only=True,
                      validator=lambda v: None if len(v) == 3 else f'expected 3 values (x, y, phi), got {len(v)}'),
        ParameterSpec('initial_sliders', [], 'Initial slider positions (m) in slider order; []: home.',
                      type='double_array', read_only=True, validator=sliders_ok),
        ParameterSpec('slider_status', list(robot.slider_status), 'Status of each slider in slider order '
                      f'({", ".join(robot.slider_names)}): one of {list(STATUSES)}. Changing it switches the '
                      'model (and the command order, see actuator_names) on the next cycle.',
                      type='string_array', validator=status_ok),
        ParameterSpec('frame_id', 'world', 'Frame of platform_pose.', read_only=True, validator=frame_id_ok),
        ParameterSpec('diagnostics_period_s', 1.0, 'Period (s) of /diagnostics (also sent on watchdog changes).',
                      range=(0.05, 60.0)),
        *input_guards.command_source_specs(),
    ]


def _rates_consistent(p) -> str | None:
    if p.publish_rate_hz > p.rate_hz:
        return f'publish_rate_hz {p.publish_rate_hz:g} must not exceed rate_hz {p.rate_hz:g}'
    return None


def _actuator_spec(node: 'SimHardware') -> ParameterSpec:
    return ParameterSpec('actuator_names', list(node.expected_actuator_names),
                         'Command order of actuator_commands (cables, then active sliders); read-only, '
                         'updated by the node when slider_status changes. Set it in a parameter file to '
                         'assert the order a controller was written for.', type='string_array', read_only=True,
                         validator=lambda v: None if tuple(v) == tuple(node.expected_actuator_names) else
                         (f'the command order for slider_status {list(node.pending_status)} is '
                          f'{list(node.expected_actuator_names)}; this parameter is read back, not chosen'))


class SimHardware(Node):
    """The simulated rig node (see the module docstring)."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        self.robot_params = declare_parameters(self, [_robot_spec()])
        self.base_robot = load_robot(self.robot_params.snapshot.robot)
        self.guard = CallbackGuard(self.get_logger(), f'{NODE_NAME}: callbacks', self.base_robot.name)
        self.pending_status = tuple(self.base_robot.slider_status)
        self.params = declare_parameters(self, ParameterTable(parameter_specs(self.base_robot),
                                                                    cross_check=_rates_consistent))
        p = self.params.snapshot
        self.pending_status = tuple(p.slider_status)
        robot = self.base_robot.with_slider_status(list(p.slider_status))
        self.owned = declare_parameters(self, [_actuator_spec(self)])
        self.params.add_listener(self._on_parameters)

        self.sim = RigSimulator(robot, self._sim_parameters(p), pose=p.initial_pose,
                                sliders=p.initial_sliders if p.initial_sliders else None)
        self._pending_robot: Robot | None = None
        self._params_dirty = False
        self.rejected = 0
        self.last_rejection = ''
        self.failure = ''
        self._was_in_hold = True
        self._step_time_s = 0.0
        self._steps = 0

        overrides = QoSOverridingOptions.with_default_policies()
        self.joint_pub = self.create_publisher(JointState, 'joint_states', qos.sensor_data(),
                                               qos_overriding_options=overrides)
        self.pose_pub = self.create_publisher(PoseStamped, 'platform_pose', qos.sensor_data(),
                                              qos_overriding_options=overrides)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.diagnostics())
        self.command_sub = self.create_subscription(Float64MultiArray, 'actuator_commands',
                                                    self.guard.wrap(self._on_command, 'actuator_commands'),
                                                    qos.commands(), qos_overriding_options=overrides)
        self.writers = input_guards.WriterWatch(self, 'actuator_commands')    # one command source
        self.writers.allowed = tuple(p.command_sources)
        self._last_wall = time.monotonic()
        self._last_diag = -math.inf
        self.timer = self.create_timer(1.0 / p.publish_rate_hz, self.guard.wrap(self._on_cycle, 'cycle'))
        self.get_logger().info(
            f'simulating {robot.name} at {p.rate_hz:g} Hz, publishing at {p.publish_rate_hz:g} Hz; '
            f'command order {list(robot.actuator_names)}; safe hold until the first command')

    # ----- parameters ------------------------------------------------------------------------------
    @property
    def expected_actuator_names(self) -> tuple:
        """Command order for the slider status in force (or accepted for the next cycle)."""
        return self.base_robot.with_slider_status(list(self.pending_status)).actuator_names

    @staticmethod
    def _sim_parameters(p) -> SimParameters:
        return SimParameters(dt=1.0 / p.rate_hz, winch_time_constant=p.winch_time_constant_s,
                             winch_rate_limit=p.winch_rate_limit if p.winch_rate_limit > 0 else None,
                             hold_tension=p.hold_tension if p.hold_tension >= 0 else None,
                             command_timeout=p.command_timeout_s)

    def _on_parameters(self, snapshot, changes) -> None:
        # Runs in the parameter service callback: record, apply on the next cycle.
        if 'slider_status' in changes:
            self.pending_status = tuple(changes['slider_status'])
            self._pending_robot = self.base_robot.with_slider_status(list(self.pending_status))
        if changes.keys() & {'command_timeout_s', 'hold_tension', 'winch_time_constant_s', 'winch_rate_limit'}:
            self._params_dirty = True
        if 'command_sources' in changes:
            self.writers.allowed = tuple(changes['command_sources'])
            self.writers.invalidate()

    def _apply_pending(self) -> None:
        if self._pending_robot is not None:
            robot, self._pending_robot = self._pending_robot, None
            old = self.sim.robot.actuator_names
            self.sim.set_robot(robot)
            self.owned.set_owned('actuator_names', list(robot.actuator_names))
            self.get_logger().info(f'slider_status {list(robot.slider_status)}: command order '
                                   f'{list(old)} -> {list(robot.actuator_names)}')
            self._last_diag = -math.inf
        if self._params_dirty:
            self._params_dirty = False
            self.sim.set_params(self._sim_parameters(self.params.snapshot))

    # ----- callbacks -------------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        if self.writers.blocked:     # a second writer: no message can be trusted (it does not say who sent it)
            self.writers.refused += 1
            return
        try:
            values = conversions.actuator_command_from_msg(msg, self.sim.robot.actuator_names)
            self.sim.set_command(values)
        except InputError as exc:
            self.rejected += 1
            self.last_rejection = str(exc)
            self.get_logger().warning(f'actuator command rejected, keeping the last good one: {exc}',
                                      throttle_duration_sec=1.0)
            self._last_diag = -math.inf

    def _on_cycle(self) -> None:
        now = time.monotonic()
        elapsed, self._last_wall = now - self._last_wall, now
        self._apply_pending()
        if self.writers.poll(now):
            self._last_diag = -math.inf
        if self.writers.blocked and not self.sim.in_hold:
            self.sim.last_command_time = -math.inf       # hold now, not after command_timeout_s
        if not self.failure:
            max_steps = max(1, int(MAX_CATCH_UP_S / self.sim.params.dt))
            t0 = time.perf_counter()
            try:
                n = self.sim.advance(elapsed, max_steps=max_steps)
            except GeometryError as exc:
                self.failure = f'simulation stopped: {exc}; joint_states no longer published'
                self.get_logger().error(self.failure)
                n = 0
            if n:
                self._step_time_s += time.perf_counter() - t0
                self._steps += n
        if not self.failure:
            # a driver that lost its state stops measuring: consumers' watchdogs then trip instead of
            # acting on a frozen sample with fresh stamps
            self._publish_state()
        in_hold = self.sim.in_hold
        if in_hold != self._was_in_hold:
            self._was_in_hold = in_hold
            if in_hold:
                self.get_logger().warning(f'no good command for {self.sim.params.command_timeout:g} s: safe hold '
                                          f'(hold tensions, sliders braked)')
            else:
                self.get_logger().info('commands received: leaving the safe hold')
            self._last_diag = -math.inf
        if now - self._last_diag >= self.params.snapshot.diagnostics_period_s:
            self._last_diag = now
            self._publish_diagnostics()

    # ----- outputs ---------------------------------------------------------------------------------
    def _publish_state(self) -> None:
        stamp = self.get_clock().now().to_msg()
        robot = self.sim.robot
        m = self.sim.measure()
        self.joint_pub.publish(conversions.joint_state_from_arrays(
            robot.joint_names, m.joint_positions, m.joint_velocities, m.joint_efforts, stamp=stamp))
        self.pose_pub.publish(conversions.pose_to_msg(self.sim.state.pose, self.params.snapshot.frame_id,
                                                      stamp=stamp))

    def diagnostic_statuses(self) -> list:
        robot, sim = self.sim.robot, self.sim
        hw = robot.name
        age = sim.state.time - sim.last_command_time
        if self.failure:
            watchdog = conversions.diagnostic_status(f'{NODE_NAME}: watchdog', 'ERROR', self.failure,
                                                     hardware_id=hw)
        elif sim.command is None:
            watchdog = conversions.diagnostic_status(
                f'{NODE_NAME}: watchdog', 'WARN', 'safe hold: waiting for the first command',
                {'in_hold': True, 'command_timeout_s': sim.params.command_timeout,
                 'hold_tensions': sim.params.hold_tensions(robot), 'commands_received': 0}, hardware_id=hw)
        else:
            watchdog = conversions.diagnostic_status(
                f'{NODE_NAME}: watchdog', 'WARN' if sim.in_hold else 'OK',
                f'safe hold: no command for {age:.2f} s' if sim.in_hold else 'commands fresh',
                {'in_hold': sim.in_hold, 'command_timeout_s': sim.params.command_timeout,
                 'last_command_age_s': age, 'hold_tensions': sim.params.hold_tensions(robot),
                 'commands_received': sim.commands_received}, hardware_id=hw)
        commands = conversions.diagnostic_status(
            f'{NODE_NAME}: commands', 'WARN' if self.rejected else 'OK',
            f'{self.rejected} command(s) rejected; last: {self.last_rejection}' if self.rejected
            else 'no command rejected', {'rejected': self.rejected, 'last_rejection': self.last_rejection,
                                         'actuator_names': list(robot.actuator_names)}, hardware_id=hw)
        sat = sim.saturation()
        problems = []
        for label, mask, names in (('tension clamped', sat.tension_clamped, robot.cable_names),
                                   ('slider force clamped', sat.slider_force_clamped, robot.slider_names),
                                   ('at end stop', sat.at_end_stop, robot.slider_names),
                                   ('cable length out of range', sat.length_out_of_range, robot.cable_names)):
            hit = [n for n, flag in zip(names, mask) if flag]
            if hit:
                problems.append(f'{label}: {", ".join(hit)}')
        saturation = conversions.diagnostic_status(
            f'{NODE_NAME}: saturation', 'WARN' if problems else 'OK', '; '.join(problems) or 'within limits',
            {'tensions': sim.state.tensions, 'tension_min': robot.tension_min, 'tension_max': robot.tension_max,
             'sliders': sim.state.sliders}, hardware_id=hw)
        step_us = 1e6 * self._step_time_s / self._steps if self._steps else 0.0
        model = conversions.diagnostic_status(
            f'{NODE_NAME}: model', 'OK', f'{robot.name}, sliders {list(robot.slider_status)}',
            {'robot': robot.name, 'slider_status': list(robot.slider_status), 'rate_hz': 1.0 / sim.params.dt,
             'sim_time_s': sim.state.time, 'mean_step_us': step_us}, hardware_id=hw)
        return [watchdog, commands, saturation, model, self.writers.status(f'{NODE_NAME}: command source', hw)]

    def _publish_diagnostics(self) -> None:
        self.diag_pub.publish(conversions.diagnostic_array(self.diagnostic_statuses() + [self.guard.status()],
                                                           stamp=self.get_clock().now().to_msg()))


def main(args: list | None = None) -> int:
    """Entry point of ``sim_hardware`` (console script and ``python -m rcdpr_ros.ros.sim_hardware``)."""
    return run_node(SimHardware, args)


if __name__ == '__main__':
    sys.exit(main())
