r"""``sim_hardware``: the simulated r-CDPR rig behind the same topics as a real driver.

It integrates :class:`rcdpr_ros.core.sim.RigSimulator` at ``rate_hz`` (fixed steps, caught up to the
wall clock on each ``publish_rate_hz`` cycle, with at most half a cycle of CPU time: an overloaded host
slows the simulated time, not the node's publishing or its taking of commands) and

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
* starts in the safe hold at power-up and goes back to it after ``command_timeout_s`` without a good
  command: a *position* hold (every winch brakes and holds its cable length, with the stiffness
  ``hold_stiffness`` and the tension ceiling ``hold_tension_ceiling``; every slider brakes), and leaves
  it on the next good command;
* accepts one command source: with a second writer on ``actuator_commands`` in the ROS graph (or one
  not in ``command_sources``) it holds at once and refuses every command, ERROR on ``/diagnostics``
  (``sim_hardware: command source``) naming the writers.

A spatial robot (``dof: 6``) runs on :class:`rcdpr_ros.core.spatial_sim.SpatialRigSimulator` (6-DOF rigid body
with gravity, winches, sliders with their weight; the same watchdog and position hold); ``platform_pose``
is then the full pose and ``initial_pose`` takes ``(x, y, z, rx, ry, rz)`` (``msg_docs/spatial.md``).

Changing ``slider_status`` at run time switches the model on the next cycle; ``actuator_names``
(read-only, owned by the node) then lists the new command order. The status is shared with the
control nodes on the latched ``slider_status`` topic, so a restarted rig comes back with the
run-time status. See ``msg_docs/`` for the contract.

Managed node (``msg_docs/lifecycle.md``): from ``configure`` on the rig integrates and publishes its
state in the safe hold; it follows ``actuator_commands`` only while **active** (inactive, commands are
counted and ignored); ``deactivate`` puts it in the hold at once. ``autostart`` (default true)
configures and activates at start-up. While active, a longer ``command_timeout_s`` is refused; its
ceiling is :data:`COMMAND_TIMEOUT_CEILING_S`.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.errors import GeometryError, InputError
from rcdpr_ros.core.robot import Robot
from rcdpr_ros.core.sim import RigSimulator, SimParameters
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.core.spatial_sim import SpatialRigSimulator
from rcdpr_ros.ros import conversions, input_guards, qos
from rcdpr_ros.ros.lifecycle import ManagedNode
from rcdpr_ros.ros.node_main import run_node
from rcdpr_ros.ros.parameters import ParameterSpec, declare_parameters, frame_id_ok, larger_weakens
from rcdpr_ros.ros.robot_node import SliderStatusLink, set_up_robot_node
from rcdpr_ros.ros.robot_parameters import autostart_spec, slider_status_spec

NODE_NAME = 'sim_hardware'
#: Largest wall-clock gap (s) one cycle catches up; a longer stall is dropped, not simulated.
MAX_CATCH_UP_S = 0.1
#: Safety ceiling of ``command_timeout_s`` (s): a rig follows a silent controller's last command no longer.
COMMAND_TIMEOUT_CEILING_S = 5.0


def parameter_specs(robot: Robot) -> list:
    """The parameters of ``sim_hardware`` besides ``robot`` (defaults depend on the robot)."""
    k = robot.n_sliders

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
                      f'goes to the safe hold; safety ceiling {COMMAND_TIMEOUT_CEILING_S:g} s.',
                      range=(0.001, COMMAND_TIMEOUT_CEILING_S), weakens=larger_weakens),
        ParameterSpec('hold_tension', -1.0, 'Pretension (N) of the power-up hold, clamped to each cable\'s '
                      'limits (the tensions closest to it that balance the platform); negative: T_min + 10 % '
                      'of (T_max - T_min).', range=(-1.0, 1e6)),
        ParameterSpec('hold_stiffness', 0.0, 'Stiffness (N/m) of a held cable (brake, drum and cable in '
                      'series); 0: T_max / 2 mm of each cable.', range=(0.0, 1e9)),
        ParameterSpec('hold_tension_ceiling', 0.0, 'Tension (N) above which a held winch\'s brake slips and '
                      'pays out cable; 0: each cable\'s T_max.', range=(0.0, 1e6)),
        ParameterSpec('winch_time_constant_s', 0.02, 'First-order time constant (s) of the winch tension '
                      'loop; 0: no lag.', range=(0.0, 10.0)),
        ParameterSpec('winch_rate_limit', 0.0, 'Largest winch tension rate (N/s); 0: 10 T_max per second.',
                      range=(0.0, 1e9)),
        _initial_pose_spec(robot),
        ParameterSpec('initial_sliders', [], 'Initial slider positions (m) in slider order; []: home.',
                      type='double_array', read_only=True, validator=sliders_ok),
        slider_status_spec(robot, 'the model (and the command order, see actuator_names)'),
        ParameterSpec('frame_id', 'world', 'Frame of platform_pose.', read_only=True, validator=frame_id_ok),
        ParameterSpec('diagnostics_period_s', 1.0, 'Period (s) of /diagnostics (also sent on watchdog changes).',
                      range=(0.05, 60.0)),
        autostart_spec(),
        *input_guards.command_source_specs(),
    ]


def _initial_pose_spec(robot: Robot) -> ParameterSpec:
    """``initial_pose``: (x, y, phi) of a planar robot; (x, y, z, rx, ry, rz) of a spatial one (default: the
    frame-box centre, identity orientation)."""
    if not is_spatial(robot):
        return ParameterSpec('initial_pose', [0.0, 0.0, 0.0], 'Initial platform pose (x m, y m, phi rad), world '
                             'frame.', read_only=True,
                             validator=lambda v: None if len(v) == 3 else
                             f'expected 3 values (x, y, phi), got {len(v)}')
    return ParameterSpec('initial_pose', [float(v) for v in robot.home_pose()], 'Initial platform pose (x, y, z m, '
                         'rotation vector rx, ry, rz rad), world frame.', read_only=True,
                         validator=lambda v: None if len(v) == 6 else
                         f'expected 6 values (x, y, z, rx, ry, rz), got {len(v)}')


def _rates_consistent(p) -> str | None:
    if p.publish_rate_hz > p.rate_hz:
        return f'publish_rate_hz {p.publish_rate_hz:g} must not exceed rate_hz {p.rate_hz:g}'
    return None


def _actuator_spec(node: 'SimHardware') -> ParameterSpec:
    return ParameterSpec('actuator_names', list(node.expected_actuator_names),
                         'Command order of actuator_commands (cables, then active sliders); read-only, '
                         'updated by the node when slider_status changes. Set it in a parameter file to '
                         'assert the order a controller was written for.', type='string_array', read_only=True,
                         owned=True,
                         validator=lambda v: None if tuple(v) == tuple(node.expected_actuator_names) else
                         (f'the command order for slider_status {list(node.model.latest.slider_status)} is '
                          f'{list(node.expected_actuator_names)}; this parameter is read back, not chosen'))


class SimHardware(ManagedNode):
    """The simulated rig node (see the module docstring): a managed (lifecycle) node."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        self.base_robot = set_up_robot_node(self, NODE_NAME, parameter_specs, cross_check=_rates_consistent,
                                            listener=self._on_parameters).base
        p = self.params.snapshot
        robot = self.model.robot
        self.owned = declare_parameters(self, [_actuator_spec(self)])

        # a spatial robot (self.spatial): the 6-DOF rig behind the same watchdog, hold, topics and diagnostics
        rig = SpatialRigSimulator if self.spatial else RigSimulator
        self.sim = rig(robot, self._sim_parameters(p), pose=p.initial_pose,
                       sliders=p.initial_sliders if p.initial_sliders else None)
        self._params_dirty = False
        self.rejected = 0
        self.ignored_inactive = 0
        self.last_rejection = ''
        self.failure = ''
        self._was_in_hold = True
        self._step_time_s = 0.0
        self._steps = 0
        self._last_diag = -math.inf
        self.link: SliderStatusLink | None = None
        self.params.refuse_weakening_while(lambda: self.is_active)
        self.get_logger().info(
            f'simulating {robot.name} at {p.rate_hz:g} Hz, publishing at {p.publish_rate_hz:g} Hz; '
            f'command order {list(robot.actuator_names)}; safe hold until the first command')
        if p.autostart:
            self.autostart()

    # ----- lifecycle -------------------------------------------------------------------------------
    def create_entities(self) -> None:
        """Publishers of the rig state (also while inactive: the rig measures in its hold), the command
        subscription (commands are followed only while active), the physics timer, the slider_status link."""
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
        self.writers.allowed = tuple(self.params.snapshot.command_sources)
        self._last_wall = time.monotonic()
        self._last_diag = -math.inf
        self.timer = self.create_timer(1.0 / self.params.snapshot.publish_rate_hz,
                                       self.guard.wrap(self._on_cycle, 'cycle'))
        self.link = SliderStatusLink(self, self.setup)

    def destroy_entities(self) -> None:
        """Cleanup: destroy the timer, the actuator_commands subscription and the publishers."""
        self.link.close()
        self.link = None
        self.destroy_timer(self.timer)
        self.destroy_subscription(self.command_sub)
        for pub in (self.joint_pub, self.pose_pub, self.diag_pub):
            self.destroy_publisher(pub)

    def deactivating(self) -> None:
        """Leaving active: the rig goes to its safe hold at once (not after the watchdog timeout)."""
        self.sim.command = None
        self._last_diag = -math.inf

    # ----- parameters ------------------------------------------------------------------------------
    @property
    def expected_actuator_names(self) -> tuple:
        """Command order for the slider status in force (or accepted for the next cycle)."""
        return self.model.latest.actuator_names

    @staticmethod
    def _sim_parameters(p) -> SimParameters:
        return SimParameters(dt=1.0 / p.rate_hz, winch_time_constant=p.winch_time_constant_s,
                             winch_rate_limit=p.winch_rate_limit if p.winch_rate_limit > 0 else None,
                             hold_tension=p.hold_tension if p.hold_tension >= 0 else None,
                             command_timeout=p.command_timeout_s,
                             hold_stiffness=p.hold_stiffness if p.hold_stiffness > 0 else None,
                             hold_tension_ceiling=p.hold_tension_ceiling if p.hold_tension_ceiling > 0 else None)

    def _on_parameters(self, snapshot, changes) -> None:
        # Runs in the parameter service callback: record, apply on the next cycle (the set-up's
        # listener already recorded a slider_status change in self.model).
        if 'slider_status' in changes and self.link is not None:
            self.link.changed(changes['slider_status'])
        if changes.keys() & {'command_timeout_s', 'hold_tension', 'winch_time_constant_s', 'winch_rate_limit',
                             'hold_stiffness', 'hold_tension_ceiling'}:
            self._params_dirty = True
        if 'command_sources' in changes and getattr(self, 'writers', None) is not None:
            self.writers.allowed = tuple(changes['command_sources'])
            self.writers.invalidate()

    def _apply_pending(self) -> None:
        robot = self.model.take()
        if robot is not None:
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
        if not self.is_active:      # configured but not active: the rig stays in its hold
            self.ignored_inactive += 1
            return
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
                # at most half a cycle of physics: an overloaded host slows the simulation, not the node
                n = self.sim.advance(elapsed, max_steps=max_steps,
                                     budget_s=0.5 / self.params.snapshot.publish_rate_hz)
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
                                          f'(winches hold their cable lengths, sliders braked)')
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
        if self.spatial:
            self.pose_pub.publish(conversions.pose6_to_msg(self.sim.state.pose(robot), self.params.snapshot.frame_id,
                                                           stamp=stamp))
        else:
            self.pose_pub.publish(conversions.pose_to_msg(self.sim.state.pose, self.params.snapshot.frame_id,
                                                          stamp=stamp))

    def diagnostic_statuses(self) -> list:
        """The diagnostic statuses of the simulated rig: watchdog, commands, saturation, model and command source."""
        robot, sim = self.sim.robot, self.sim
        hw = robot.name
        age = sim.state.time - sim.last_command_time
        if self.failure:
            watchdog = conversions.diagnostic_status(f'{NODE_NAME}: watchdog', 'ERROR', self.failure,
                                                     hardware_id=hw)
        elif not self.is_active:
            watchdog = conversions.diagnostic_status(
                f'{NODE_NAME}: watchdog', 'WARN', f'safe hold: {self.lifecycle_state}, commands ignored',
                {'in_hold': True, 'lifecycle_state': self.lifecycle_state,
                 'command_timeout_s': sim.params.command_timeout, 'hold_tensions': sim.params.hold_tensions(robot),
                 'commands_ignored_inactive': self.ignored_inactive,
                 'commands_received': sim.commands_received}, hardware_id=hw)
        elif sim.command is None:
            watchdog = conversions.diagnostic_status(
                f'{NODE_NAME}: watchdog', 'WARN', 'safe hold: waiting for the first command',
                {'in_hold': True, 'hold': 'position', 'command_timeout_s': sim.params.command_timeout,
                 'hold_tensions': sim.params.hold_tensions(robot),
                 'hold_tension_ceiling': sim.params.hold_ceilings(robot), 'commands_received': 0}, hardware_id=hw)
        else:
            watchdog = conversions.diagnostic_status(
                f'{NODE_NAME}: watchdog', 'WARN' if sim.in_hold else 'OK',
                f'safe hold: no command for {age:.2f} s' if sim.in_hold else 'commands fresh',
                {'in_hold': sim.in_hold, 'hold': 'position', 'command_timeout_s': sim.params.command_timeout,
                 'last_command_age_s': age, 'hold_tensions': sim.params.hold_tensions(robot),
                 'hold_tension_ceiling': sim.params.hold_ceilings(robot),
                 'commands_received': sim.commands_received}, hardware_id=hw)
        commands = conversions.diagnostic_status(
            f'{NODE_NAME}: commands', 'WARN' if self.rejected else 'OK',
            f'{self.rejected} command(s) rejected; last: {self.last_rejection}' if self.rejected
            else 'no command rejected', {'rejected': self.rejected, 'last_rejection': self.last_rejection,
                                         'actuator_names': list(robot.actuator_names)}, hardware_id=hw)
        saturation = self._saturation_status(robot, sim, hw)
        step_us = 1e6 * self._step_time_s / self._steps if self._steps else 0.0
        model = conversions.diagnostic_status(
            f'{NODE_NAME}: model', 'OK', f'{robot.name}, sliders {list(robot.slider_status)}',
            {'robot': robot.name, 'slider_status': list(robot.slider_status), 'rate_hz': 1.0 / sim.params.dt,
             'sim_time_s': sim.state.time, 'mean_step_us': step_us, 'lifecycle_state': self.lifecycle_state,
             'slider_status_adopted': self.link.adopted if self.link is not None else 0}, hardware_id=hw)
        return [watchdog, commands, saturation, model, self.writers.status(f'{NODE_NAME}: command source', hw)]

    @staticmethod
    def _saturation_status(robot: Robot, sim: RigSimulator, hw: str):
        """``saturation``: WARN for a clamped command, a slider at a mechanical end stop or pushed against a
        travel end, a cable length out of range, a brake slipping at its tension ceiling, or the platform
        in contact with the frame or an exit point. A slider parked at a travel end (e.g. homed there) is
        not at an end stop (``msg_docs/driver_contract.md``)."""
        sat = sim.saturation()
        problems = []
        for label, mask, names in (('tension clamped', sat.tension_clamped, robot.cable_names),
                                   ('slider force clamped', sat.slider_force_clamped, robot.slider_names),
                                   ('at end stop', sat.at_end_stop, robot.slider_names),
                                   ('cable length out of range', sat.length_out_of_range, robot.cable_names),
                                   ('brake slipping at the tension ceiling', sat.brake_slipping, robot.cable_names)):
            hit = [n for n, flag in zip(names, mask) if flag]
            if hit:
                problems.append(f'{label}: {", ".join(hit)}')
        if sat.in_contact:
            problems.append('platform in contact with the frame or an exit point')
        stops = [n for n, at in zip(robot.slider_names, sat.at_end_stop) if at]
        return conversions.diagnostic_status(
            f'{NODE_NAME}: saturation', 'WARN' if problems else 'OK', '; '.join(problems) or 'within limits',
            {'tensions': sim.state.tensions, 'tension_min': robot.tension_min, 'tension_max': robot.tension_max,
             'sliders': sim.state.sliders, 'at_end_stop': stops}, hardware_id=hw)

    def _publish_diagnostics(self) -> None:
        self.diag_pub.publish(conversions.diagnostic_array(self.diagnostic_statuses() + [self.guard.status()],
                                                           stamp=self.get_clock().now().to_msg()))


def main(args: list | None = None) -> int:
    """Entry point of ``sim_hardware`` (console script and ``python -m rcdpr_ros.ros.sim_hardware``)."""
    return run_node(SimHardware, args)


if __name__ == '__main__':
    sys.exit(main())
