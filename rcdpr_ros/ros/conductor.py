r"""The in-process conductor of ``rcdpr demo``: sends goals, changes parameters, records the run.

:class:`Conductor` is a :class:`~rcdpr_ros.ros.background_node.BackgroundNode` (an rclpy node in its
own context, spun by a background executor thread). It

* publishes ``goal_pose`` (reliable keep-last-1, frame ``world``);
* records ``platform_pose`` (ground truth of ``sim_hardware``), ``joint_states`` (tensions and slider
  positions), ``actuator_commands`` (every command, checked against the robot's bounds
  independently of the allocator, see :func:`command_violations`), ``aws_summary`` and the
  ``/diagnostics`` of ``tension_allocator`` and ``pose_controller``;
* sets parameters of the other nodes through their ``set_parameters`` services
  (:meth:`~rcdpr_ros.ros.background_node.BackgroundNode.set_parameters`, node names relative to the
  suite's namespace).

Records are plain lists of ``(monotonic time, value)`` guarded by a lock; :meth:`Conductor.snapshot`
copies them for the plot and the summary.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.core.robot import Robot
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.ros import conversions, qos
from rcdpr_ros.ros.background_node import BackgroundNode

__all__ = ['Conductor', 'Recording', 'command_violations']


def command_violations(robot: Robot, names: Sequence[str], values: Sequence[float], tol: float = 1e-9) -> list:
    """Entries of an actuator command outside the robot's limits (or not finite), as readable strings.

    Cables must be within ``[T_min, T_max]``, sliders within ``[F_min, F_max]`` (N); unknown names are
    violations too.
    """
    bounds = {}
    for i, n in enumerate(robot.cable_names):
        bounds[n] = (robot.tension_min[i], robot.tension_max[i])
    for j, n in enumerate(robot.slider_names):
        bounds[n] = (robot.slider_force_min[j], robot.slider_force_max[j])
    out = []
    if len(names) != len(values):
        return [f'{len(values)} values for {len(names)} names']
    for n, v in zip(names, values):
        if n not in bounds:
            out.append(f'{n}: unknown actuator')
        elif not math.isfinite(v):
            out.append(f'{n}: non-finite {v}')
        else:
            lo, hi = bounds[n]
            band = tol * (1.0 + max(abs(lo), abs(hi)))
            if not lo - band <= v <= hi + band:
                out.append(f'{n}: {v:.6g} N outside [{lo:g}, {hi:g}]')
    return out


@dataclass
class Recording:
    """Copies of the conductor's records (times are ``time.monotonic()`` seconds)."""

    poses: list = field(default_factory=list)          # (t, (3,) or (6,) ground truth)
    estimates: list = field(default_factory=list)      # (t, (3,) or (6,))
    tensions: list = field(default_factory=list)       # (t, (n,)) measured
    sliders: list = field(default_factory=list)        # (t, (k,)) measured
    margins: list = field(default_factory=list)        # (t, capacity margin)
    commands: list = field(default_factory=list)       # (t, names, (m,))
    violations: list = field(default_factory=list)     # (t, reason)
    allocator: list = field(default_factory=list)      # (t, {key: value}) diagnostics of the allocator
    controller: list = field(default_factory=list)     # (t, {key: value}) pose_controller: goal


class Conductor(BackgroundNode):
    """The demo's rclpy node, spun in a background thread (see the module docstring).

    Parameters
    ----------
    robot : Robot
        The rig (names and limits for the checks).
    domain_id : int
        ROS domain of the suite.
    namespace : str
        Namespace of the suite's nodes ('' for none).
    """

    def __init__(self, robot: Robot, domain_id: int | None = None, namespace: str = ''):
        self.robot = robot
        spatial = is_spatial(robot)    # full poses (x, y, z, rx, ry, rz) of a spatial robot
        self._pose_from_msg = conversions.pose6_from_msg if spatial else conversions.pose_from_msg
        self._pose_to_msg = conversions.pose6_to_msg if spatial else conversions.pose_to_msg
        self._lock = threading.Lock()
        self.rec = Recording()
        self.counts = {'poses': 0, 'commands': 0, 'joint_states': 0}
        super().__init__('demo_conductor', domain_id, namespace)
        node = self.node
        node.create_subscription(PoseStamped, 'platform_pose', lambda m: self._on_pose(m, 'poses'), qos.sensor_data())
        node.create_subscription(PoseStamped, 'platform_pose_estimate', lambda m: self._on_pose(m, 'estimates'),
                                 qos.sensor_data())
        node.create_subscription(JointState, 'joint_states', self._on_joints, qos.sensor_data())
        node.create_subscription(Float64MultiArray, 'actuator_commands', self._on_command, qos.commands())
        node.create_subscription(Float64MultiArray, 'aws_summary', self._on_aws, qos.latched())
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos.diagnostics())
        self.goal_pub = node.create_publisher(PoseStamped, 'goal_pose', qos.commands())

    # ----- callbacks -----------------------------------------------------------------------------
    def _on_pose(self, msg: PoseStamped, record: str) -> None:
        """Record a pose in ``poses`` (ground truth, counted) or ``estimates``."""
        try:
            pose, _ = self._pose_from_msg(msg)
        except RcdprError:
            return
        with self._lock:
            getattr(self.rec, record).append((time.monotonic(), pose))
            if record in self.counts:
                self.counts[record] += 1

    def _on_joints(self, msg: JointState) -> None:
        r = self.robot
        try:
            js = conversions.joint_state_to_arrays(msg, r.joint_names, allow_extra=True, require_effort=True)
        except RcdprError:
            return
        t = time.monotonic()
        with self._lock:
            self.rec.tensions.append((t, js.select(r.cable_names).efforts))
            self.rec.sliders.append((t, js.select(r.slider_names).positions))
            self.counts['joint_states'] += 1

    def _on_command(self, msg: Float64MultiArray) -> None:
        t = time.monotonic()
        label = msg.layout.dim[0].label if len(msg.layout.dim) == 1 else ''
        names = tuple(label.split(':', 1)[1].split(',')) if label.startswith('actuators:') else ()
        values = np.asarray(msg.data, dtype=float)
        problems = command_violations(self.robot, names, values) if names else \
            ['actuator command without an actuators: label']
        with self._lock:
            self.rec.commands.append((t, names, values))
            self.counts['commands'] += 1
            for p in problems:
                self.rec.violations.append((t, p))

    def _on_aws(self, msg: Float64MultiArray) -> None:
        try:
            d = conversions.aws_summary_from_msg(msg)
        except RcdprError:
            return
        with self._lock:
            self.rec.margins.append((time.monotonic(), d['capacity_margin']))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        t = time.monotonic()
        for st in msg.status:
            if st.name == 'tension_allocator: allocation':
                with self._lock:
                    self.rec.allocator.append((t, {kv.key: kv.value for kv in st.values} | {'message': st.message}))
            elif st.name == 'pose_controller: goal':
                with self._lock:
                    self.rec.controller.append((t, {kv.key: kv.value for kv in st.values} | {'message': st.message,
                                                                                             'level': st.level}))

    # ----- queries -------------------------------------------------------------------------------
    def latest(self, what: str) -> Any:
        """Latest recorded value of ``poses``, ``tensions``, ``sliders``, ``margins``, ... (or None)."""
        with self._lock:
            items = getattr(self.rec, what)
            return items[-1] if items else None

    def snapshot(self) -> Recording:
        """A copy of everything recorded so far (taken under the lock)."""
        with self._lock:
            return Recording(**{k: list(v) for k, v in self.rec.__dict__.items()})

    def since(self, what: str, t0: float) -> list:
        """The recorded ``what`` items stamped at or after ``t0``."""
        with self._lock:
            return [item for item in getattr(self.rec, what) if item[0] >= t0]

    # ----- actions -------------------------------------------------------------------------------
    def send_goal(self, pose: Sequence[float]) -> None:
        """Publish ``pose`` as a goal pose in the world frame, stamped now."""
        self.goal_pub.publish(self._pose_to_msg(pose, 'world', stamp=self.node.get_clock().now().to_msg()))
