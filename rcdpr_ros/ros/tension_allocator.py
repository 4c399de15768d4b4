r"""``tension_allocator``: cable tensions and slider forces for every wrench command (real-time QP).

Subscribes

* ``wrench_command`` (``geometry_msgs/WrenchStamped``, reliable keep-last-1): the platform wrench to
  produce; ``header.frame_id`` ``'world'`` or ``''`` (world) or ``'platform'``; other frames are
  rejected (throttled warning, counted in ``/diagnostics`` with the reason);
* ``joint_states`` (sensor data): the node runs its own forward kinematics, warm-started, so it does not
  depend on ``model_node``; the wrench Jacobian of each new configuration is built here, outside the
  command path;
* ``slider_targets`` (``sensor_msgs/JointState``, reliable): hold targets (m) of active sliders; an
  optional ``velocity`` (m/s) marks a moving target (extrapolated up to 50 ms, and the feed-forward
  ``v_t`` of the hold law).

Per wrench command it solves the allocation QP (:mod:`rcdpr_ros.core.allocation`, persistent DAQP,
warm-started) with the slider-equilibrium rows fed by the hold law
``a_des = clip(kp (s_ref - s) + kd (v_ref - v), +-a_max)`` (the reference moves to each new target at
``slider_max_speed``; at rest ``v_ref = 0``, the contract's ``clip(kp (s_t - s) - kd v)``), and publishes

* ``actuator_commands`` (``std_msgs/Float64MultiArray``, reliable keep-last-1): labelled
  ``actuators:<names>``; ``command_layout`` ``actuator_names`` (default) sends every cable tension then
  every *active* slider force, the order of ``sim_hardware``'s ``actuator_names``; ``all_sliders`` sends
  every cable then every slider (0 for locked / passive ones);
* ``achieved_wrench`` (``geometry_msgs/WrenchStamped``, reliable keep-last-1): ``J x`` in the frame and
  with the stamp of the command;
* ``/diagnostics`` every ``diagnostics_period_s`` (default 0.5 s): counts of optimal, infeasible
  (least-violation answer), fallback (last safe command / safe hold) and rejected cycles, solve time
  p50 / p99 / max over the period, state age, and the age of the commands' stamps
  (``command_age_ms_*``: with ``pose_controller`` that is the delay from the joint-state sample to
  the allocation).

A spatial robot (``dof: 6``): the 6 x n loop (:class:`rcdpr_ros.core.spatial_allocation_loop.SpatialAllocationLoop`)
reads all six fields of ``wrench_command`` and writes all six of ``achieved_wrench`` (``msg_docs/spatial.md``).

Safety: every command is checked (finite, inside the actuator bounds) right before it is published;
if the allocator fails, the last safe command (or the safe hold: hold tension, sliders balancing their
cable's rail pull) goes out instead. An infeasible wrench gives the least-violation command and a
WARN diagnostic. Without a usable ``joint_states`` sample for ``state_timeout_s`` the node **stops
publishing commands** (the driver's watchdog then brakes the sliders and holds the cables, the safe
state of the rig), says why on ``/diagnostics``, and resumes on the next good sample.

Managed node (``msg_docs/lifecycle.md``): topics exist from ``configure`` on; commands and
``achieved_wrench`` go out only while **active** (inactive, wrench commands are counted as
``inactive`` and not answered). ``autostart`` (default true) configures and activates at start-up.
While active, parameter changes that weaken safety are refused. ``slider_status`` follows the latched
``slider_status`` topic of the rig (:mod:`rcdpr_ros.ros.robot_node`), so a restarted allocator comes
back with the run-time status.
"""
from __future__ import annotations

import collections
import math
import sys
import time
from typing import Any

import numpy as np
import scipy.optimize  # noqa: F401 - the least-violation fallback: imported at start-up, not in a command
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.allocation import STATUS_INFEASIBLE, STATUS_OPTIMAL, AllocationSettings, solver_problem
from rcdpr_ros.core.allocation_loop import (COMMAND_FRAMES, STATUS_HOLD, STATUS_LAST_SAFE, AllocationLoop,
                                            SliderHoldGains, command_in_layout)
from rcdpr_ros.core.errors import ConfigError, InputError, RcdprError
from rcdpr_ros.core.kinematics import cable_length_problems
from rcdpr_ros.core.limits import check_slider_targets
from rcdpr_ros.core.plausibility import ImplausibleSample, JointPlausibility
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.core.spatial_allocation_loop import SpatialAllocationLoop
from rcdpr_ros.core.spatial_pose_control import SPATIAL_ALLOCATOR
from rcdpr_ros.ros import conversions, hot_path, input_guards, qos
from rcdpr_ros.ros.node_main import run_node
from rcdpr_ros.ros.lifecycle import ManagedNode
from rcdpr_ros.ros.parameters import ParameterSpec, larger_weakens, one_of, zero_or_larger_weakens
from rcdpr_ros.ros.robot_node import SliderStatusLink, set_up_robot_node
from rcdpr_ros.ros.robot_parameters import autostart_spec, formulation_spec, slider_status_spec

NODE_NAME = 'tension_allocator'
#: Solve times kept for the percentiles of one diagnostics period.
SOLVE_TIME_WINDOW = 20000
LAYOUTS = ('actuator_names', 'all_sliders')
STAMP_POLICIES = ('reject', 'report')
#: Statistics counter of each output status.
STATUS_COUNTERS = {STATUS_OPTIMAL: 'optimal', STATUS_INFEASIBLE: 'infeasible', STATUS_LAST_SAFE: 'last_safe',
                   STATUS_HOLD: 'safe_hold'}


def parameter_specs(robot) -> list:
    """Parameters of ``tension_allocator`` besides ``robot``.

    Changes marked ``weakens`` (longer timeouts, higher slider limits, a looser stamp check, the rate
    limit raised or switched off) are refused while the node is active. A spatial robot's default
    ``tension_reference`` is :data:`~rcdpr_ros.core.spatial_pose_control.SPATIAL_ALLOCATOR`'s.
    """
    return [
        formulation_spec(closed_loop=True, robot=robot),
        ParameterSpec('solver', 'daqp', 'QP backend: daqp (persistent, warm-started), quadprog, osqp, nullspace, '
                      'closed_form or qpsolvers:<name>.', read_only=True, validator=solver_problem),
        slider_status_spec(robot),
        ParameterSpec('tension_reference', SPATIAL_ALLOCATOR['tension_reference'] if is_spatial(robot) else 15.0,
                      'Preferred cable tension T_ref (N) of the objective '
                      '||T - T_ref||^2; negative: the middle of each cable\'s tension range.', range=(-1.0, 1e6)),
        ParameterSpec('tension_weight', 1.0, 'Weight of ||T - T_ref||^2.', range=(1e-9, 1e9)),
        ParameterSpec('slider_force_weight', 1.0, 'Weight of ||F||^2 (slider forces).', range=(1e-9, 1e9)),
        ParameterSpec('rate_weight', 0.0, 'Weight of ||x - x_prev||^2 (smoothness between commands).',
                      range=(0.0, 1e9)),
        ParameterSpec('max_step', 0.0, 'Rate limit: largest change of any actuator force between two commands (N); '
                      '0 disables it.', range=(0.0, 1e6), weakens=zero_or_larger_weakens),
        ParameterSpec('slider_kp', 25.0, 'Slider hold stiffness kp (1/s^2) of a_des = clip(kp (s_t - s) - kd v).',
                      range=(0.0, 1e5)),
        ParameterSpec('slider_kd', 9.0, 'Slider hold damping kd (1/s).', range=(0.0, 1e4)),
        ParameterSpec('slider_max_accel', 4.0, 'a_max (m/s^2) of the slider hold law.', range=(1e-3, 100.0),
                      weakens=larger_weakens),
        ParameterSpec('slider_max_speed', 0.2, 'Speed (m/s) at which a slider\'s hold reference moves to a new '
                      'target.', range=(1e-3, 10.0), weakens=larger_weakens),
        ParameterSpec('state_timeout_s', 0.2, 'Without a usable joint_states sample for this long (s) the node '
                      'stops publishing commands (the driver\'s watchdog takes over).', range=(0.005, 60.0),
                      weakens=larger_weakens),
        ParameterSpec('stamp_tolerance_s', 1.0, 'joint_states stamps further than this from the clock (s) are '
                      'stale (replayed, frozen or skewed sensor data; see stale_stamps).', range=(0.001, 1e6),
                      weakens=larger_weakens),
        ParameterSpec('stale_stamps', 'reject', 'joint_states samples with a stale stamp or one older than the '
                      'previous sample: reject (not used; the state watchdog then stops the commands) or report '
                      '(used, with a warning; for drivers whose clock is not synchronised).',
                      validator=one_of(*STAMP_POLICIES), weakens=lambda old, new: old == 'reject' != new),
        ParameterSpec('hold_tension', -1.0, 'Cable tension (N) of the safe hold command; negative: T_min + 10 % '
                      'of the range.', range=(-1.0, 1e6)),
        ParameterSpec('command_layout', 'actuator_names', 'actuator_commands layout: actuator_names (cables then '
                      'active sliders, sim_hardware\'s order) or all_sliders (cables then every slider, 0 for '
                      'locked and passive ones).', read_only=True, validator=one_of(*LAYOUTS)),
        ParameterSpec('fk_tolerance', 1e-9, 'Forward kinematics stops when the pose step is below this (m, rad).',
                      range=(1e-14, 1e-3)),
        ParameterSpec('diagnostics_period_s', 0.5, 'Period (s) of the aggregated /diagnostics.', range=(0.05, 60.0)),
        autostart_spec(),
        *input_guards.plausibility_specs(),
        *input_guards.slider_target_specs(),
        *input_guards.command_source_specs(),
    ]


class _Stats:
    """Counters of one diagnostics period and of the whole run."""

    KEYS = ('commands', 'optimal', 'infeasible', 'last_safe', 'safe_hold', 'rejected', 'stale', 'inactive')

    def __init__(self) -> None:
        self.total = dict.fromkeys(self.KEYS, 0)
        self.window = dict.fromkeys(self.KEYS, 0)
        self.solve_times: collections.deque = collections.deque(maxlen=SOLVE_TIME_WINDOW)
        self.cycle_times: collections.deque = collections.deque(maxlen=SOLVE_TIME_WINDOW)
        self.ages: collections.deque = collections.deque(maxlen=SOLVE_TIME_WINDOW)

    def count(self, key: str) -> None:
        self.total[key] += 1
        self.window[key] += 1

    def roll(self) -> tuple:
        window, times, cycles, ages = dict(self.window), list(self.solve_times), list(self.cycle_times), \
            list(self.ages)
        self.window = dict.fromkeys(self.KEYS, 0)
        self.solve_times.clear()
        self.cycle_times.clear()
        self.ages.clear()
        return window, times, cycles, ages


class TensionAllocatorNode(ManagedNode):
    """The allocator node (see the module docstring): a managed (lifecycle) node.

    Parameters are declared and the robot loaded at construction; topics, the diagnostics timer and the
    ``slider_status`` link are created in ``on_configure`` and destroyed in ``on_cleanup``. Commands go
    out only while active; inactive, wrench commands are counted and not answered (the rig's watchdog
    holds). With ``autostart`` (default) the node configures and activates itself.
    """

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **hot_path.without_type_description_service(kwargs))
        self._log = hot_path.ThrottledLogger(self.get_logger())
        base = set_up_robot_node(self, NODE_NAME, parameter_specs, listener=self._on_parameters).base
        p = self.params.snapshot
        # a spatial robot (self.spatial): the 6 x n loop and the six-field wrench messages (same topics,
        # checks and guard)
        self._wrench_from_msg = conversions.wrench6_from_msg if self.spatial else conversions.wrench_from_msg
        self._fill_wrench_msg = conversions.fill_wrench6_msg if self.spatial else conversions.fill_wrench_msg
        self.loop = self._new_loop(self.model.robot, p)
        self._rebuild = False
        input_guards.refuse_sim_time_without_clock(self)
        self.plausibility = JointPlausibility(self.model.robot, input_guards.plausibility_limits(p))
        self.plausibility_report = input_guards.PlausibilityReport(self.plausibility, f'{NODE_NAME}: joint_states',
                                                                   base.name)
        self.stats = _Stats()
        self.last_state_time = -math.inf
        self.last_state_error = ''
        self.last_rejection = ''
        self.last_fallback = ''
        self.last_target_problem = ''
        self.length_problem = ''
        self.stamps = conversions.StampWatch()
        self._pending_state = None
        self.extra_joints = conversions.ExtraJointWatch()
        self.stale = True
        self._last_diag = self._window_start = time.monotonic()
        self._last_output = None
        self._writer: conversions.ActuatorCommandWriter | None = None
        self._achieved_msg = WrenchStamped()    # reused: publish() serialises it at once
        self.link: SliderStatusLink | None = None
        self.params.refuse_weakening_while(lambda: self.is_active)
        self.get_logger().info(f'allocating for {base.name} ({p.formulation}, {p.solver}); command order '
                               f'{list(self._layout_names(self.model.robot))}')
        if p.autostart:
            self.autostart()

    # ----- lifecycle -------------------------------------------------------------------------------
    def create_entities(self) -> None:
        """Configure: create the actuator_commands / achieved_wrench publishers, the /diagnostics publisher, the
        joint_states, wrench_command and slider_targets subscriptions and the diagnostics timer."""
        overrides = QoSOverridingOptions.with_default_policies()
        # hot-path entities without polled QoS event handlers (see rcdpr_ros.ros.hot_path)
        quiet_pub, quiet_sub = hot_path.quiet_publisher(), hot_path.quiet_subscription()
        self.command_pub = self.create_lifecycle_publisher(Float64MultiArray, 'actuator_commands', qos.commands(),
                                                           qos_overriding_options=overrides,
                                                           event_callbacks=quiet_pub)
        self.achieved_pub = self.create_lifecycle_publisher(WrenchStamped, 'achieved_wrench', qos.commands(),
                                                            qos_overriding_options=overrides,
                                                            event_callbacks=quiet_pub)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.diagnostics())
        guarded = self.guard.wrap
        self.joint_sub = self.create_subscription(JointState, 'joint_states',
                                                  guarded(self._on_joint_state, 'joint_states'),
                                                  qos.sensor_data(), qos_overriding_options=overrides,
                                                  event_callbacks=quiet_sub)
        self.wrench_sub = self.create_subscription(WrenchStamped, 'wrench_command',
                                                   guarded(self._on_wrench, 'wrench_command'),
                                                   qos.commands(), qos_overriding_options=overrides,
                                                   event_callbacks=quiet_sub)
        self.target_sub = self.create_subscription(JointState, 'slider_targets',
                                                   guarded(self._on_targets, 'slider_targets'),
                                                   qos.commands(), qos_overriding_options=overrides)
        self.diag_timer = self.create_timer(0.05, guarded(self._on_diag_timer, 'diagnostics_timer'))
        self.writers = input_guards.WriterWatch(self, 'wrench_command')    # one command source
        self.writers.allowed = tuple(self.params.snapshot.command_sources)
        self.link = SliderStatusLink(self, self.setup)

    def destroy_entities(self) -> None:
        """Cleanup: destroy the timer, subscriptions and publishers created by :meth:`create_entities`."""
        self.link.close()
        self.link = None
        self.destroy_timer(self.diag_timer)
        for sub in (self.joint_sub, self.wrench_sub, self.target_sub):
            self.destroy_subscription(sub)
        self.destroy_lifecycle_publisher(self.command_pub)
        self.destroy_lifecycle_publisher(self.achieved_pub)
        self.destroy_publisher(self.diag_pub)
        self._pending_state, self.stale, self._writer = None, True, None

    # ----- parameters ------------------------------------------------------------------------------
    @staticmethod
    def _settings(p) -> AllocationSettings:
        return AllocationSettings(tension_reference=p.tension_reference if p.tension_reference >= 0 else None,
                                  tension_weight=p.tension_weight, slider_force_weight=p.slider_force_weight,
                                  rate_weight=p.rate_weight, max_step=p.max_step if p.max_step > 0 else None)

    @staticmethod
    def _hold(p) -> SliderHoldGains:
        return SliderHoldGains(kp=p.slider_kp, kd=p.slider_kd, max_accel=p.slider_max_accel,
                               max_speed=p.slider_max_speed)

    def _on_parameters(self, snapshot, changes) -> None:
        # Runs in the parameter service callback: record, apply on the next cycle (the set-up's
        # listener already recorded a slider_status change in self.model).
        if 'slider_status' in changes and self.link is not None:
            self.link.changed(changes['slider_status'])
        if changes.keys() & {s.name for s in input_guards.plausibility_specs()}:
            self.plausibility.limits = input_guards.plausibility_limits(snapshot)
        if 'command_sources' in changes and getattr(self, 'writers', None) is not None:
            self.writers.allowed = tuple(changes['command_sources'])
            self.writers.invalidate()
        if changes.keys() - {'slider_status', 'state_timeout_s', 'diagnostics_period_s'}:
            self._rebuild = True

    def _apply_pending(self) -> None:
        robot = self.model.take()
        if robot is not None:
            self.loop.set_robot(robot)
            self.get_logger().info(f'slider_status {list(robot.slider_status)}: command order '
                                   f'{list(self._layout_names(robot))}')
            self._last_diag = -math.inf
        if self._rebuild:
            self._rebuild = False
            p = self.params.snapshot
            loop = self.loop
            try:
                new = self._new_loop(loop.robot, p)
            except ConfigError as exc:  # pragma: no cover - the parameter validators catch this first
                self.get_logger().error(f'parameters not applied: {exc}')
                return
            new.carry_state_from(loop)
            self.loop = new

    def _new_loop(self, robot, p) -> AllocationLoop:
        """The allocation loop of ``robot`` with the parameters ``p`` (the spatial one for a 6-DOF robot).

        Raises
        ------
        ConfigError
            The parameters do not fit the robot (e.g. ``formulation: paper`` on a spatial robot).
        """
        args = (robot, p.formulation, p.solver, self._settings(p), self._hold(p),
                p.hold_tension if p.hold_tension >= 0 else None, p.fk_tolerance)
        if not self.spatial:
            return AllocationLoop(*args)
        try:
            return SpatialAllocationLoop(*args)
        except InputError as exc:
            raise ConfigError(str(exc)) from exc

    def _layout_names(self, robot) -> tuple:
        if self.params.snapshot.command_layout == 'all_sliders':
            return robot.cable_names + robot.slider_names
        return robot.actuator_names

    # ----- inputs ----------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        # Only keep the newest sample: its conversion and kinematics run once, when a command (or the
        # diagnostics timer) needs them, so a flood of samples cannot starve the commands.
        self._pending_state = (msg, time.monotonic())

    def _state_failed(self, exc: Exception | str) -> None:
        self.last_state_error = str(exc)
        self._log.warning(f'joint_states not usable: {exc}', 1.0)

    def _check_stamp(self, stamp: float) -> bool:
        """Whether a sample's stamp makes it usable: a stale or backwards stamp (:class:`StampWatch`) is
        reported; with ``stale_stamps: reject`` (the default) such a sample is not used either."""
        p = self.params.snapshot
        problem = self.stamps.check(stamp, self.get_clock().now().nanoseconds * 1e-9, p.stamp_tolerance_s)
        if not problem:
            return True
        if p.stale_stamps == 'reject':
            self._state_failed(f'{problem}: sample not used (clock skew or replayed data? '
                               f'stale_stamps:=report uses such samples)')
            return False
        self._log.warning(f'{problem} (clock skew or replayed data?); still commanding', 2.0)
        return True

    def _refresh_state(self) -> None:
        """Forward kinematics and Jacobian of the newest sample, if one arrived since the last call."""
        pending, self._pending_state = self._pending_state, None
        if pending is None:
            return
        msg, arrival = pending
        self._apply_pending()
        robot = self.loop.robot
        try:
            js = conversions.joint_state_to_arrays(msg, robot.joint_names, allow_extra=True)
            sl, cb = js.select(robot.slider_names), js.select(robot.cable_names)
        except RcdprError as exc:
            self._state_failed(exc)
            return
        extra = self.extra_joints.check(msg, robot.joint_names)
        if extra:
            self.get_logger().warning(f'joint_states: ignoring joint(s) {extra} that {robot.name} does not have')
        if not self._check_stamp(js.stamp):
            return
        try:
            # finite but implausible values: a jump is rejected, a wrong velocity replaced (named on /diagnostics)
            checked = self.plausibility.check(sl.positions, cb.positions, sl.velocities, cb.velocities,
                                              input_guards.sample_time(sl.stamp))
            if self.plausibility_report.sample(checked):
                self._log.warning(f'joint_states: {self.plausibility_report.last_problem}', 1.0)
            self.loop.update_state(sl.positions, cb.positions, checked.slider_velocities, stamp=sl.stamp)
            self.plausibility.accept(checked)
        except RcdprError as exc:
            if isinstance(exc, ImplausibleSample):
                self.plausibility_report.rejected(str(exc))
            self._state_failed(exc)
            return
        self.last_state_time = arrival
        out = cable_length_problems(robot, cb.positions)
        self.length_problem = '; '.join(out)
        if out:
            self._log.warning(f'rig outside its admissible configurations: {self.length_problem}', 2.0)
        if self.stale:
            self.stale = False
            self.get_logger().info('joint_states fresh: commanding')
            self._last_diag = -math.inf

    def _on_targets(self, msg: JointState) -> None:
        self._apply_pending()
        if len(msg.position) != len(msg.name):
            problems = [f'{len(msg.name)} names but {len(msg.position)} positions']
        else:
            # speed limit and carriage separation first: refused entries are dropped, the others applied
            p, est = self.params.snapshot, self.loop.estimate
            problems, refused = check_slider_targets(self.loop.robot, msg.name, msg.position, msg.velocity,
                                                     self.loop.targets, None if est is None else est.sliders,
                                                     p.slider_max_speed, p.slider_min_separation)
            keep = [i for i, n in enumerate(msg.name) if n not in refused]
            velocity = [msg.velocity[i] for i in keep] if len(msg.velocity) == len(msg.name) else list(msg.velocity)
            problems += self.loop.set_slider_targets([msg.name[i] for i in keep], [msg.position[i] for i in keep],
                                                     velocity, now=time.monotonic())
        if problems:
            self.last_target_problem = '; '.join(problems)
            self._log.warning(f'slider_targets: {self.last_target_problem}', 1.0)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        if not self.is_active:      # configured but not active: no command goes out
            self.stats.count('inactive')
            return
        t_start = time.perf_counter()
        if self.writers.blocked:     # a second writer: no request can be trusted, the driver holds
            self.writers.refused += 1
            return
        self._apply_pending()
        self._refresh_state()
        now = time.monotonic()
        p = self.params.snapshot
        timeout = p.state_timeout_s
        if self.loop.estimate is None or now - self.last_state_time > timeout:
            self.stats.count('stale')
            if not self.stale:
                self.stale = True
                self.get_logger().warning(f'no usable joint_states for {timeout:g} s: not commanding '
                                          f'(the driver holds safely)')
                self._last_diag = -math.inf
            return
        frame = msg.header.frame_id
        try:
            if frame not in COMMAND_FRAMES:
                raise conversions.ConversionError(
                    'WrenchStamped.header.frame_id', f"{frame!r} is not 'world', 'platform' or '' (world)")
            wrench, _ = self._wrench_from_msg(msg)
        except RcdprError as exc:
            self.stats.count('rejected')
            self.last_rejection = str(exc)
            self._log.warning(f'wrench_command rejected: {exc}', 1.0)
            return
        out = self.loop.command(wrench, frame, now)   # guarded: finite, in bounds, else last safe, else hold
        status = out.status
        if p.command_layout == 'actuator_names':      # the loop's own order (out.names)
            layout, out_values = out.names, out.command
        else:
            layout, out_values = command_in_layout(self.loop.robot, out.command, p.command_layout)
        if self._writer is None or self._writer.names != layout:
            self._writer = conversions.ActuatorCommandWriter(layout)
        self.command_pub.publish(self._writer(out_values))
        self.stats.cycle_times.append(time.perf_counter() - t_start)
        sent = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if sent > 0.0:   # age of the wrench request at the time its command goes out (ROS time)
            self.stats.ages.append(self.get_clock().now().nanoseconds * 1e-9 - sent)
        self.stats.count('commands')
        self.stats.count(STATUS_COUNTERS.get(status, 'infeasible'))
        self.stats.solve_times.append(out.solve_time)
        if out.message and status != STATUS_OPTIMAL:
            self.last_fallback = out.message
        self.achieved_pub.publish(self._fill_wrench_msg(self._achieved_msg, out.achieved, frame, msg.header.stamp))
        self._last_output = out
        if status != STATUS_OPTIMAL:
            self._log.warning(f'allocation {status}: {self.last_fallback or "least-violation command"}', 1.0)

    # ----- diagnostics -----------------------------------------------------------------------------
    def diagnostic_statuses(self, window: dict, times: list, cycles: list, period: float,
                            ages: list = ()) -> list:
        """The diagnostic statuses of the allocator (solve times, cycle times, sample ages, status counts)."""
        robot, hw = self.loop.robot, self.loop.robot.name
        tot = self.stats.total
        t = np.array(times) * 1e3 if times else np.zeros(0)
        c = np.array(cycles) * 1e3 if cycles else np.zeros(0)
        a = np.array(ages) * 1e3 if ages else np.zeros(0)

        def pct(a, q):
            return float(np.percentile(a, q)) if a.size else 0.0

        values = {
            'commands': window['commands'], 'optimal': window['optimal'], 'infeasible': window['infeasible'],
            'last_safe': window['last_safe'], 'safe_hold': window['safe_hold'], 'rejected': window['rejected'],
            'stale': window['stale'], 'rate_hz': window['commands'] / period if period > 0 else 0.0,
            'solve_ms_p50': pct(t, 50), 'solve_ms_p99': pct(t, 99), 'solve_ms_max': float(t.max()) if t.size else 0.0,
            'cycle_ms_p99': pct(c, 99), 'command_age_ms_p50': pct(a, 50), 'command_age_ms_p99': pct(a, 99),
            'total_commands': tot['commands'], 'total_optimal': tot['optimal'],
            'total_infeasible': tot['infeasible'], 'total_fallback': tot['last_safe'] + tot['safe_hold'],
            'total_rejected': tot['rejected'], 'last_rejection': self.last_rejection,
            'last_fallback': self.last_fallback, 'state_age_s': time.monotonic() - self.last_state_time,
            'command_names': list(self._layout_names(robot)), 'slider_status': list(robot.slider_status),
            'slider_targets': [float(x) if math.isfinite(x) else 0.0 for x in self.loop.targets],
        }
        if self._last_output is not None:
            values['last_command'] = self._last_output.command
            values['last_status'] = self._last_output.status
        values.update({'state_stamp_age_s': self.stamps.age, 'state_stamp_backwards': self.stamps.backwards,
                       'cable_length_problem': self.length_problem, 'ignored_joints': self.extra_joints.extra})
        values.update({'lifecycle_state': self.lifecycle_state, 'inactive': window['inactive'],
                       'slider_status_adopted': self.link.adopted if self.link is not None else 0})
        stale = self.stale or values['state_age_s'] > self.params.snapshot.state_timeout_s
        if not self.is_active:
            level, message = 'WARN', (f'{self.lifecycle_state}: not commanding ({window["inactive"]} wrench '
                                      f'command(s) not answered)')
        elif stale:
            why = 'waiting for joint_states' if self.loop.estimate is None else \
                f'not commanding: no usable joint_states for {values["state_age_s"]:.2f} s'
            if self.last_state_error:
                why += f' (last error: {self.last_state_error})'
            level, message = 'WARN', why
        else:
            problems, level = [], 'OK'
            if window['last_safe'] or window['safe_hold']:
                problems.append(f'fallback commands sent: {self.last_fallback}')
                level = 'ERROR'
            if window['infeasible']:
                problems.append(f'{window["infeasible"]} infeasible cycle(s): least-violation commands')
            if window['rejected']:
                problems.append(f'{window["rejected"]} wrench command(s) rejected: {self.last_rejection}')
            if self.length_problem:
                problems.append(f'outside the admissible configurations: {self.length_problem}')
            if self.stamps.recent():
                problems.append(self.stamps.recent())
            if problems:
                level = 'ERROR' if level == 'ERROR' else 'WARN'
                message = '; '.join(problems)
            elif window['commands'] == 0:
                message = 'idle: no wrench_command'
            else:
                message = f'{window["optimal"]} optimal cycle(s)'
        status = conversions.diagnostic_status(f'{NODE_NAME}: allocation', level, message, values, hardware_id=hw)
        return [status, self.plausibility_report.status(), self.writers.status(f'{NODE_NAME}: command source', hw)]

    def _on_diag_timer(self) -> None:
        if self.writers.poll():
            self._last_diag = -math.inf
        self._refresh_state()   # keeps the state fresh (and its problems known) without commands
        now = time.monotonic()
        period = now - self._last_diag
        if period < self.params.snapshot.diagnostics_period_s:
            return
        self._last_diag = now
        period, self._window_start = now - self._window_start, now
        window, times, cycles, ages = self.stats.roll()
        statuses = self.diagnostic_statuses(window, times, cycles, period, ages) + [self.guard.status()]
        self.diag_pub.publish(conversions.diagnostic_array(statuses, stamp=self.get_clock().now().to_msg()))


def main(args: list | None = None) -> int:
    """Entry point of ``tension_allocator`` (console script and ``python -m rcdpr_ros.ros.tension_allocator``)."""
    return run_node(TensionAllocatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
