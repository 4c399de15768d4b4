r"""``model_node``: pose and twist estimates, wrench Jacobian and available wrench set from ``joint_states``.

Per ``joint_states`` sample (``sensor_msgs/JointState``, sensor-data QoS, matched by name; at most
``max_rate_hz``, faster samples are skipped and counted):

* forward kinematics from the cable lengths and slider coordinates, warm-started from the last
  estimate -> ``platform_pose_estimate`` (``geometry_msgs/PoseStamped``, frame ``frame_id``, sensor
  data QoS, stamp of the joint state);
* least-squares twist from the joint velocities (``l_dot = J_l twist + J_s s_dot``; implausible or
  missing velocities replaced by the differentiated positions, a sample that jumps further than the
  joints can move rejected: :mod:`rcdpr_ros.core.plausibility`, ``model_node: joint_states``) ->
  ``platform_twist_estimate`` (``geometry_msgs/TwistStamped``, world frame, sensor data QoS);
* ``wrench_jacobian`` (``std_msgs/Float64MultiArray``, reliable keep-last-1, with every sample but at
  most ``jacobian_max_rate_hz``, default 200 Hz): rows ``fx, fy, mz`` (the
  platform wrench per unit actuator force, frame ``aws_frame``) then one ``equilibrium_<slider>`` row
  per active or passive slider (statics: ``F_j - c_i T_i = m_j a_j`` for active, ``c_i T_i = 0`` for
  passive sliders); columns = the robot's ``actuator_names`` (cables, then active sliders).

On a timer at ``aws_rate_hz`` (the heavier part, on the latest configuration only):

* ``aws_summary`` (labelled ``Float64MultiArray``, transient local): ``capacity_margin, feasible,
  wrench_closure, volume, images, hull_vertices, internal_vertices, facets``;
* ``aws_polytope`` (``visualization_msgs/Marker`` TRIANGLE_LIST, transient local): the available
  wrench set drawn in ``marker_frame`` around the platform position, axes ``(f_x, f_y, m_z)`` scaled
  by ``marker_scale`` (m per N, m per N, m per N m);
* the same numbers on ``/diagnostics`` (``model_node: aws``), with ``model_node: estimate``.

A spatial robot (``dof: 6``): SE(3) estimates (full pose and twist), 6-row Jacobians, the 6D capacity
margin of the gravity hold box on ``aws_summary`` and the robot in 3D on ``robot_markers``
(``visualization_msgs/MarkerArray``) instead of ``aws_polytope`` (``msg_docs/spatial.md``).

``slider_status`` may change at run time; the next sample uses the new model. It is shared on the
latched ``slider_status`` topic (:mod:`rcdpr_ros.ros.robot_node`): a change made on another node of the
rig reaches this one, and a restarted node gets the run-time status back.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from rcdpr_ros.core.aws import aws_summary, available_wrench_set
from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.core.estimation import ConfigurationEstimate, ConfigurationEstimator
from rcdpr_ros.core.kinematics import cable_length_problems
from rcdpr_ros.core.plausibility import ImplausibleSample, JointPlausibility
from rcdpr_ros.core.se3 import spatial_geometry
from rcdpr_ros.core.spatial_estimation import SpatialConfigurationEstimator
from rcdpr_ros.core.spatial_pose_control import DEFAULT_WRENCH_BOX
from rcdpr_ros.core.spatial_statics import gravity_box, spatial_aws_summary, spatial_wrench_jacobian
from rcdpr_ros.core.wrench import wrench_jacobian
from rcdpr_ros.ros import conversions, hot_path, input_guards, qos
from rcdpr_ros.ros.node_main import run_node
from rcdpr_ros.ros.parameters import ParameterSpec, frame_id_ok, one_of
from rcdpr_ros.ros.robot_node import SliderStatusLink, set_up_robot_node
from rcdpr_ros.ros.robot_parameters import (formulation_spec, required_wrench_box_spec, required_wrench_set,
                                            slider_status_spec)

NODE_NAME = 'model_node'


def parameter_specs(robot) -> list:
    """Parameters of ``model_node`` besides ``robot``."""
    return [
        formulation_spec(robot=robot),
        slider_status_spec(robot),
        required_wrench_box_spec(),
        ParameterSpec('aws_rate_hz', 10.0, 'Rate (Hz) of the available-wrench-set computation (aws_summary, '
                      'aws_polytope, diagnostics) on the latest configuration.', range=(0.1, 100.0), read_only=True),
        ParameterSpec('max_rate_hz', 500.0, 'Largest rate (Hz) of processed joint_states samples; faster ones are '
                      'skipped (counted), so a flood cannot make the estimates lag; 0: every sample.',
                      range=(0.0, 100000.0)),
        ParameterSpec('jacobian_max_rate_hz', 200.0, 'wrench_jacobian goes out with every joint-state sample, '
                      'at most this often (Hz); 0: every sample.', range=(0.0, 10000.0)),
        ParameterSpec('fk_tolerance', 1e-9, 'Forward kinematics stops when the pose step is below this (m, rad).',
                      range=(1e-14, 1e-3)),
        ParameterSpec('frame_id', 'world', 'Frame of platform_pose_estimate and platform_twist_estimate.',
                      read_only=True, validator=frame_id_ok),
        ParameterSpec('aws_frame', 'platform', 'Frame of the wrench_jacobian rows and of the available wrench '
                      'set (platform or world).', validator=one_of('platform', 'world')),
        ParameterSpec('marker_frame', 'world', 'frame_id of the aws_polytope marker; it is drawn around the '
                      'platform position (world) or at the origin of this frame (any other frame).',
                      validator=frame_id_ok),
        ParameterSpec('marker_scale', [0.005, 0.005, 0.1], 'Marker axes per wrench unit: m per N (f_x, f_y) '
                      'and m per N m (m_z).', range=(1e-9, 1e3),
                      validator=lambda v: None if len(v) == 3 else f'expected 3 values, got {len(v)}'),
        ParameterSpec('state_timeout_s', 0.5, 'joint_states older than this (s) mark the estimate stale in '
                      '/diagnostics.', range=(0.01, 60.0)),
        ParameterSpec('stamp_tolerance_s', 1.0, 'joint_states stamps further than this from the clock (s) are '
                      'reported (replayed or skewed sensor data).', range=(0.001, 1e6)),
        ParameterSpec('diagnostics_period_s', 1.0, 'Period (s) of /diagnostics.', range=(0.05, 60.0)),
        *input_guards.plausibility_specs(),
    ]


class ModelNode(Node):
    """The model node (see the module docstring)."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **hot_path.without_type_description_service(kwargs))
        self._log = hot_path.ThrottledLogger(self.get_logger())
        base = set_up_robot_node(self, NODE_NAME, parameter_specs, listener=self._on_parameters).base
        p = self.params.snapshot
        # a spatial robot (self.spatial): the SE(3) estimator, full poses and twists, 6-row Jacobians, the
        # 6D margin and the robot drawn in 3D on robot_markers (same topics, checks and diagnostics otherwise)
        estimator = SpatialConfigurationEstimator if self.spatial else ConfigurationEstimator
        self.estimator = estimator(self.model.robot, p.fk_tolerance)
        self._pose_to_msg = conversions.pose6_to_msg if self.spatial else conversions.pose_to_msg
        self._twist_to_msg = conversions.twist6_to_msg if self.spatial else conversions.twist_to_msg
        self._tensions = np.zeros(base.n_cables)
        self._fk_tolerance_dirty = False
        self.plausibility = JointPlausibility(self.model.robot, input_guards.plausibility_limits(p))
        self.plausibility_report = input_guards.PlausibilityReport(self.plausibility, f'{NODE_NAME}: joint_states',
                                                                   base.name)

        self.received = self.published = self.rejected = self.fk_failures = self.skipped = 0
        self._next_sample_time = -math.inf
        self.last_error = ''
        self.last_state_time = -math.inf
        self._last_jacobian_time = -math.inf
        self.stamps = conversions.StampWatch()
        self.length_problem = ''
        self.extra_joints = conversions.ExtraJointWatch()
        self._aws_dirty = False
        self._aws_values: dict = {}
        self._aws_error = ''
        self._aws_time_s = 0.0
        self._last_diag = -math.inf

        overrides = QoSOverridingOptions.with_default_policies()
        quiet_pub, quiet_sub = hot_path.quiet_publisher(), hot_path.quiet_subscription()
        self.pose_pub = self.create_publisher(PoseStamped, 'platform_pose_estimate', qos.sensor_data(),
                                              qos_overriding_options=overrides, event_callbacks=quiet_pub)
        self.twist_pub = self.create_publisher(TwistStamped, 'platform_twist_estimate', qos.sensor_data(),
                                               qos_overriding_options=overrides, event_callbacks=quiet_pub)
        self.jacobian_pub = self.create_publisher(Float64MultiArray, 'wrench_jacobian', qos.commands(),
                                                  qos_overriding_options=overrides, event_callbacks=quiet_pub)
        self.aws_pub = self.create_publisher(Float64MultiArray, 'aws_summary', qos.latched(),
                                             qos_overriding_options=overrides)
        self.marker_pub = self.create_publisher(Marker, 'aws_polytope', qos.latched(),
                                                qos_overriding_options=overrides)
        if self.spatial:
            self.robot_marker_pub = self.create_publisher(MarkerArray, 'robot_markers', qos.latched(),
                                                          qos_overriding_options=overrides)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.diagnostics())
        self.joint_sub = self.create_subscription(JointState, 'joint_states',
                                                  self.guard.wrap(self._on_joint_state, 'joint_states'),
                                                  qos.sensor_data(), qos_overriding_options=overrides,
                                                  event_callbacks=quiet_sub)
        self.aws_timer = self.create_timer(1.0 / p.aws_rate_hz, self.guard.wrap(self._on_aws_timer, 'aws_timer'))
        self.diag_timer = self.create_timer(0.1, self.guard.wrap(self._on_diag_timer, 'diagnostics_timer'))
        self.link = SliderStatusLink(self, self.setup)
        input_guards.refuse_sim_time_without_clock(self)
        self.get_logger().info(f'modelling {base.name} ({p.formulation}), sliders {list(p.slider_status)}; '
                               f'AWS at {p.aws_rate_hz:g} Hz')

    # ----- parameters ------------------------------------------------------------------------------
    def _on_parameters(self, snapshot, changes) -> None:
        # (the set-up's listener already recorded a slider_status change in self.model)
        if 'slider_status' in changes:
            self.link.changed(changes['slider_status'])
        if 'fk_tolerance' in changes:
            self._fk_tolerance_dirty = True
        if changes.keys() & {s.name for s in input_guards.plausibility_specs()}:
            self.plausibility.limits = input_guards.plausibility_limits(snapshot)
        self._aws_dirty = True
        self._last_diag = -math.inf

    def _apply_pending(self) -> None:
        robot = self.model.take()
        if robot is not None:
            self.estimator.set_robot(robot)
            self.get_logger().info(f'slider_status {list(robot.slider_status)}: model switched')
        if self._fk_tolerance_dirty:
            self._fk_tolerance_dirty = False
            self.estimator.tolerance = self.params.snapshot.fk_tolerance

    # ----- joint states ----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        self.received += 1
        cap = self.params.snapshot.max_rate_hz
        if cap > 0:
            # a flood: keep up with the newest samples instead of queueing (max_rate_hz on average; the
            # schedule advances one period per sample, so jitter around the nominal rate is not skipped)
            now = time.monotonic()
            if now < self._next_sample_time:
                self.skipped += 1
                return
            self._next_sample_time = max(self._next_sample_time + 1.0 / cap, now - 1.0 / cap)
        self._apply_pending()
        robot = self.model.robot
        try:
            js = conversions.joint_state_to_arrays(msg, robot.joint_names, allow_extra=True)
            extra = self.extra_joints.check(msg, robot.joint_names)
            if extra:
                self.get_logger().warning(f'joint_states: ignoring joint(s) {extra} that {robot.name} does not have')
            sl, cb = js.select(robot.slider_names), js.select(robot.cable_names)
            # finite but implausible values: a jump is rejected, a wrong velocity replaced (named on /diagnostics)
            checked = self.plausibility.check(sl.positions, cb.positions, sl.velocities, cb.velocities,
                                              input_guards.sample_time(js.stamp))
            if self.plausibility_report.sample(checked):
                self._log.warning(f'joint_states: {self.plausibility_report.last_problem}', 1.0)
            est = self.estimator.update(sl.positions, cb.positions, checked.slider_velocities,
                                        checked.cable_velocities, stamp=js.stamp)
            self.plausibility.accept(checked)
            if cb.efforts is not None:
                self._tensions = cb.efforts
        except RcdprError as exc:
            self.rejected += 1
            if isinstance(exc, ImplausibleSample):
                self.plausibility_report.rejected(str(exc))
            if isinstance(exc, (conversions.ConversionError, ImplausibleSample)):
                self.last_error = f'joint_states rejected: {exc}'
            else:
                self.fk_failures += 1
                self.last_error = f'estimate failed: {exc}'
            self._log.warning(self.last_error, 1.0)
            return
        self.last_state_time = time.monotonic()
        self._check_sample(js.stamp, cb.positions, robot)
        frame = self.params.snapshot.frame_id
        self.pose_pub.publish(self._pose_to_msg(est.pose, frame, stamp=msg.header.stamp))
        self.twist_pub.publish(self._twist_to_msg(est.twist, frame, stamp=msg.header.stamp))
        self.published += 1
        self._aws_dirty = True
        cap = self.params.snapshot.jacobian_max_rate_hz
        if cap > 0 and self.last_state_time - self._last_jacobian_time < 0.9 / cap:   # (10 % jitter allowed)
            return
        self._last_jacobian_time = self.last_state_time
        p = self.params.snapshot
        try:
            jac = (spatial_wrench_jacobian if self.spatial else wrench_jacobian)(robot, est.pose, est.sliders,
                                                                                 p.formulation, p.aws_frame)
        except RcdprError as exc:  # pragma: no cover - FK succeeded at this configuration
            self.last_error = f'wrench Jacobian failed: {exc}'
            self._log.warning(self.last_error, 1.0)
            return
        rows = jac.rows + tuple(f'equilibrium_{robot.slider_names[j]}' for j in jac.equality_sliders)
        self.jacobian_pub.publish(conversions.matrix_to_msg(np.vstack([jac.matrix, jac.equality_matrix]), rows,
                                                            jac.columns))
        self._aws_dirty = True

    def _check_sample(self, stamp: float, lengths: np.ndarray, robot) -> None:
        """Report stamps far from the clock or going backwards, and cable lengths out of their range."""
        problem = self.stamps.check(stamp, self.get_clock().now().nanoseconds * 1e-9,
                                    self.params.snapshot.stamp_tolerance_s)
        if problem:
            self._log.warning(f'{problem} (clock skew or replayed data?)', 2.0)
        out = cable_length_problems(robot, lengths)
        if out:
            self.length_problem = '; '.join(out)
            self._log.warning(f'rig outside its admissible configurations: {self.length_problem}', 2.0)
        else:
            self.length_problem = ''

    # ----- available wrench set --------------------------------------------------------------------
    def _on_aws_timer(self) -> None:
        self._apply_pending()
        est = self.estimator.last
        if est is None or not self._aws_dirty:
            return
        self._aws_dirty = False
        p, robot = self.params.snapshot, self.model.robot
        t0 = time.perf_counter()
        try:
            values, publish = (self._spatial_aws if self.spatial else self._planar_aws)(est, robot, p)
        except RcdprError as exc:
            self._aws_error = f'available wrench set failed: {exc}'
            self._log.warning(self._aws_error, 2.0)
            return
        self._aws_error = ''
        self._aws_time_s = time.perf_counter() - t0
        self._aws_values = values
        publish(self.get_clock().now().to_msg())

    def _planar_aws(self, est: ConfigurationEstimate, robot, p) -> tuple:
        """``(aws values, publish(stamp))``: the planar polytope and its summary, published on ``aws_summary``
        and ``aws_polytope``."""
        poly = available_wrench_set(robot, est.pose, est.sliders, p.formulation, p.aws_frame)
        summary = aws_summary(robot, est.pose, est.sliders, p.formulation,
                              required_wrench_set(p.required_wrench_box), frame=p.aws_frame, polytope_result=poly)

        def publish(stamp) -> None:
            self.aws_pub.publish(conversions.aws_summary_to_msg(summary))
            self.marker_pub.publish(self._marker(poly, est, stamp))

        return {k: getattr(summary, k) for k in conversions.AWS_SUMMARY_FIELDS}, publish

    def _spatial_aws(self, est: ConfigurationEstimate, robot, p) -> tuple:
        """``(aws values, publish(stamp))``: the 6D capacity margin of the gravity hold box (the pose
        controller's required set) on ``aws_summary`` (volume and vertex counts -1: not computed for a
        6D set), and the robot on ``robot_markers`` (no 3D polytope of a 6D set)."""
        required = gravity_box(robot, est.pose, DEFAULT_WRENCH_BOX, p.aws_frame)
        s = spatial_aws_summary(robot, est.pose, est.sliders, required, frame=p.aws_frame)
        geometry = spatial_geometry(robot, est.pose, est.sliders)
        values = {'capacity_margin': s['capacity_margin'], 'feasible': s['feasible'],
                  'wrench_closure': s['wrench_closure'], 'volume': -1.0, 'images': -1, 'hull_vertices': -1,
                  'internal_vertices': -1, 'facets': -1}

        def publish(stamp) -> None:
            self.aws_pub.publish(conversions.aws_summary_to_msg(values))
            self.robot_marker_pub.publish(conversions.robot_markers(robot, geometry, self._tensions,
                                                                    frame_id=p.frame_id, stamp=stamp))

        return values, publish

    def _marker(self, poly, est: ConfigurationEstimate, stamp) -> Marker:
        p = self.params.snapshot
        offset = (est.pose[0], est.pose[1], 0.0) if p.marker_frame == p.frame_id else (0.0, 0.0, 0.0)
        color = (0.2, 0.6, 1.0, 0.5) if self._aws_values.get('feasible') else (1.0, 0.3, 0.2, 0.5)
        return conversions.triangle_list_marker(poly.vertices if poly.triangles.size else np.zeros((0, 3)),
                                                poly.triangles, frame_id=p.marker_frame, scale=p.marker_scale,
                                                offset=offset, ns='aws', color=color, stamp=stamp)

    # ----- diagnostics -----------------------------------------------------------------------------
    def diagnostic_statuses(self) -> list:
        """The diagnostic statuses of the model node: pose estimate (and its staleness), plausibility, AWS."""
        robot, hw = self.model.robot, self.model.robot.name
        est = self.estimator.last
        age = time.monotonic() - self.last_state_time
        stale = age > self.params.snapshot.state_timeout_s
        if est is None:
            level, message = 'WARN', 'waiting for joint_states' + (f' ({self.last_error})' if self.last_error else '')
        elif stale:
            level, message = 'WARN', f'stale: no usable joint_states for {age:.2f} s'
        else:
            notes = []
            if self.length_problem:
                notes.append(f'outside the admissible configurations: {self.length_problem}')
            if self.stamps.recent():
                notes.append(self.stamps.recent())
            if notes:
                level, message = 'WARN', 'estimating; ' + '; '.join(notes)
            elif self.last_error and self.rejected:
                level, message = 'OK', f'estimating; {self.rejected} sample(s) rejected, last: {self.last_error}'
            else:
                level, message = 'OK', 'estimating'
        values = {'received': self.received, 'published': self.published, 'rejected': self.rejected,
                  'skipped': self.skipped,
                  'fk_failures': self.fk_failures, 'last_error': self.last_error,
                  'slider_status': list(robot.slider_status), 'formulation': self.params.snapshot.formulation,
                  'state_stamp_age_s': self.stamps.age, 'cable_length_problem': self.length_problem,
                  'ignored_joints': self.extra_joints.extra}
        if est is not None:
            values.update({'pose': est.pose, 'twist': est.twist, 'sliders': est.sliders,
                           'fk_residual_m': est.residual, 'fk_iterations': est.iterations, 'state_age_s': age})
        statuses = [conversions.diagnostic_status(f'{NODE_NAME}: estimate', level, message, values, hardware_id=hw),
                    self.plausibility_report.status()]
        if self._aws_error:
            statuses.append(conversions.diagnostic_status(f'{NODE_NAME}: aws', 'ERROR', self._aws_error,
                                                          hardware_id=hw))
        elif self._aws_values:
            v = self._aws_values
            ok = v['feasible']
            statuses.append(conversions.diagnostic_status(
                f'{NODE_NAME}: aws', 'OK' if ok else 'WARN',
                f'capacity margin {v["capacity_margin"]:.3g}' + ('' if ok else ': required wrench set not available'),
                {**v, 'frame': self.params.snapshot.aws_frame, 'compute_time_s': self._aws_time_s}, hardware_id=hw))
        return statuses

    def _on_diag_timer(self) -> None:
        now = time.monotonic()
        if now - self._last_diag < self.params.snapshot.diagnostics_period_s:
            return
        self._last_diag = now
        self.diag_pub.publish(conversions.diagnostic_array(self.diagnostic_statuses() + [self.guard.status()],
                                                           stamp=self.get_clock().now().to_msg()))


def main(args: list | None = None) -> int:
    """Entry point of ``model_node`` (console script and ``python -m rcdpr_ros.ros.model_node``)."""
    return run_node(ModelNode, args)


if __name__ == '__main__':
    sys.exit(main())
