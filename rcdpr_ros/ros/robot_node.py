r"""The set-up every node that models the robot shares, and the run-time slider status they share.

:func:`set_up_robot_node` is the one start-up sequence of ``model_node``, ``tension_allocator``,
``pose_controller`` and ``sim_hardware``:

1. declare ``robot`` (read-only) and load it (:func:`~rcdpr_ros.core.robot.load_robot`; a bad robot
   file raises :class:`~rcdpr_ros.core.errors.ConfigError`, which ``run_node`` turns into exit 2);
2. build the node's :class:`~rcdpr_ros.ros.callback_guard.CallbackGuard` (``'<node>: callbacks'``);
3. declare the node's parameter table (its defaults may depend on the robot);
4. hold the slider status in a :class:`~rcdpr_ros.ros.robot_parameters.PendingRobot` (a change is
   applied by the node's next cycle, never inside the parameter service);
5. register the node's listener for accepted parameter changes;
6. when the node starts with ``use_sim_time: true``, watch for ``/clock`` on the steady clock and say
   on ``/diagnostics`` while none arrives (:class:`~rcdpr_ros.ros.input_guards.SimTimeWatch`).

The run-time ``slider_status`` has one home on the graph: the latched topic ``slider_status``
(:class:`SliderStatusLink`, ``diagnostic_msgs/DiagnosticArray``, reliable, transient local, depth 1;
see ``msg_docs/slider_status.md``). A node whose ``slider_status`` parameter is changed at run time
publishes the new status with the time of the change; every other node of the rig adopts a status
newer than its own (through its own parameter, so the same validation applies) and republishes it
with the same time. So a change made on any one node reaches the whole rig, and a node that is
killed and restarted gets the run-time status back from the others' latched samples instead of
starting with the robot file's.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.time import Time

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import Robot, load_robot
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.ros import conversions, qos
from rcdpr_ros.ros.callback_guard import CallbackGuard
from rcdpr_ros.ros.input_guards import SimTimeWatch
from rcdpr_ros.ros.parameters import DeclaredParameters, ParameterTable, declare_parameters
from rcdpr_ros.ros.robot_parameters import PendingRobot, robot_spec

__all__ = ['RobotNodeSetup', 'set_up_robot_node', 'SliderStatusLink', 'SLIDER_STATUS_TOPIC',
           'slider_status_msg', 'slider_status_from_msg']

#: Topic of the run-time slider status (relative: it follows the node namespace).
SLIDER_STATUS_TOPIC = 'slider_status'
#: ``DiagnosticStatus.name`` of a ``slider_status`` sample.
STATUS_NAME = 'slider_status'

SpecsFor = Callable[[Robot], Iterable]
Listener = Callable[[Any, dict], None]


@dataclass
class RobotNodeSetup:
    """What :func:`set_up_robot_node` built.

    Attributes
    ----------
    base : Robot
        The robot as loaded (statuses from the file).
    guard : CallbackGuard
    robot_params : DeclaredParameters
        The ``robot`` parameter.
    params : DeclaredParameters
        The node's own table.
    model : PendingRobot
        The robot with the slider status in force, and the change pending for the next cycle.
    clock_watch : SimTimeWatch
        Reports a missing ``/clock`` when the node started with ``use_sim_time: true``.
    """

    base: Robot
    guard: CallbackGuard
    robot_params: DeclaredParameters
    params: DeclaredParameters
    model: PendingRobot
    clock_watch: SimTimeWatch


def set_up_robot_node(node: Any, node_name: str, specs_for: SpecsFor, *, cross_check: Callable | None = None,
                      cross_check_for: Callable | None = None, listener: Listener | None = None) -> RobotNodeSetup:
    """Run the shared start-up sequence (see the module docstring) on ``node``.

    Sets on ``node`` what every robot node reads: ``setup`` (the returned record), ``robot_params``,
    ``guard``, ``params``, ``model`` and ``spatial`` (whether the robot is a spatial, 6-DOF one).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (a plain or a lifecycle node).
    node_name : str
        Name used in the guard's diagnostic status (``'<node_name>: callbacks'``).
    specs_for : callable
        ``specs_for(robot) -> ParameterSpec rows`` of the node's table; it must contain ``slider_status``.
    cross_check : callable, optional
        Rule between parameters (see :class:`~rcdpr_ros.ros.parameters.ParameterTable`).
    cross_check_for : callable, optional
        ``cross_check_for(robot) -> cross_check``: a rule that depends on the loaded robot (e.g. the gain
        bounds derived from its mass); takes the place of ``cross_check``.
    listener : callable, optional
        ``listener(snapshot, changes)`` after each accepted update of the table (keep it short).

    Raises
    ------
    ConfigError
        The robot cannot be loaded, or the start-up parameters are rejected.
    """
    robot_params = declare_parameters(node, [robot_spec()])
    base = load_robot(robot_params.snapshot.robot)
    guard = CallbackGuard(node.get_logger(), f'{node_name}: callbacks', base.name)
    if cross_check_for is not None:
        cross_check = cross_check_for(base)
    params = declare_parameters(node, ParameterTable(specs_for(base), cross_check=cross_check))
    model = PendingRobot(base, params.snapshot.slider_status)

    def on_change(snapshot: Any, changes: dict) -> None:
        if 'slider_status' in changes:
            model.request(changes['slider_status'])
        if listener is not None:
            listener(snapshot, changes)

    params.add_listener(on_change)
    clock_watch = SimTimeWatch(node, node_name, base.name)
    setup = RobotNodeSetup(base=base, guard=guard, robot_params=robot_params, params=params, model=model,
                           clock_watch=clock_watch)
    node.setup, node.robot_params, node.guard, node.params, node.model = setup, robot_params, guard, params, model
    node.spatial = is_spatial(base)
    return setup


# ---------------------------------------------------------------------------------------------------
# the shared run-time slider status
# ---------------------------------------------------------------------------------------------------

def slider_status_msg(robot: Robot, status: Iterable[str], stamp_ns: int, source: str) -> DiagnosticArray:
    """A ``slider_status`` sample: one status, one ``KeyValue`` (slider name -> status) per slider.

    ``header.stamp`` is the time of the change (not of the publication); ``hardware_id`` the robot
    name; ``message`` the node where the change was made.
    """
    values = dict(zip(robot.slider_names, status))
    st = conversions.diagnostic_status(STATUS_NAME, 'OK', source, values, hardware_id=robot.name)
    return conversions.diagnostic_array([st], stamp=Time(nanoseconds=int(stamp_ns)).to_msg())


def slider_status_from_msg(msg: DiagnosticArray, robot: Robot) -> tuple:
    """``(status tuple, stamp_ns, source)`` of a ``slider_status`` sample for ``robot``.

    Raises
    ------
    ConfigError
        Not a sample of this robot (other ``hardware_id``, missing or unknown sliders).
    """
    found = [st for st in msg.status if st.name == STATUS_NAME]
    if len(found) != 1:
        raise ConfigError(f'slider_status: expected one status named {STATUS_NAME!r}, got {len(found)}')
    st = found[0]
    if st.hardware_id != robot.name:
        raise ConfigError(f'slider_status: hardware_id {st.hardware_id!r} is not the robot {robot.name!r}')
    values = {kv.key: kv.value for kv in st.values}
    if set(values) != set(robot.slider_names):
        raise ConfigError(f'slider_status: sliders {sorted(values)} are not {list(robot.slider_names)}')
    status = tuple(values[n] for n in robot.slider_names)
    robot.with_slider_status(list(status))     # validates the statuses (ConfigError)
    stamp = msg.header.stamp
    return status, int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec), st.message


class SliderStatusLink:
    """A node's end of the ``slider_status`` topic (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
    setup : RobotNodeSetup
        The node's set-up (its ``slider_status`` parameter and robot).

    Notes
    -----
    Create it once the node's other entities exist (in ``on_configure`` for a lifecycle node) and
    :meth:`close` it with them. The node calls :meth:`changed` from its parameter listener.
    """

    def __init__(self, node: Any, setup: RobotNodeSetup):
        self.node = node
        self.setup = setup
        self.stamp_ns = 0          # time of the status in force; 0: the start-up value (file or -p)
        self.adopted = 0
        self.last_problem = ''
        self._adopting: tuple | None = None
        self.pub = node.create_publisher(DiagnosticArray, SLIDER_STATUS_TOPIC, qos.latched())
        listen = qos.latched()
        listen.depth = 10           # one latched sample per node of the rig
        self.sub = node.create_subscription(DiagnosticArray, SLIDER_STATUS_TOPIC,
                                            setup.guard.wrap(self._on_status, SLIDER_STATUS_TOPIC), listen)

    def changed(self, status: Iterable[str]) -> None:
        """The node's ``slider_status`` parameter was set to ``status``: publish it (newest wins)."""
        status = tuple(status)
        if self._adopting is not None and self._adopting[0] == status:
            stamp, source = self._adopting[1], self._adopting[2]
        else:
            # system time, not the node's ROS clock: a node with use_sim_time and no /clock still orders
            # its changes (the nodes of a rig share a machine or a synchronised clock)
            stamp, source = time.time_ns(), self.node.get_fully_qualified_name()
        self._adopting = None
        self.stamp_ns = max(self.stamp_ns, stamp)
        self.pub.publish(slider_status_msg(self.setup.base, status, stamp, source))

    def _on_status(self, msg: DiagnosticArray) -> None:
        try:
            status, stamp, source = slider_status_from_msg(msg, self.setup.base)
        except ConfigError as exc:
            self.last_problem = str(exc)
            self.node.get_logger().warning(f'{SLIDER_STATUS_TOPIC} sample ignored: {exc}',
                                           throttle_duration_sec=5.0)
            return
        if stamp <= self.stamp_ns:
            return
        current = tuple(self.setup.params.snapshot.slider_status)
        if status == current:
            self.stamp_ns = stamp
            return
        self._adopting = (status, stamp, source)
        result = self.node.set_parameters([Parameter('slider_status', Parameter.Type.STRING_ARRAY,
                                                     list(status))])[0]
        if not result.successful:
            self._adopting = None
            self.last_problem = f'slider_status {list(status)} from {source} refused: {result.reason}'
            self.node.get_logger().error(self.last_problem)
            return
        self.adopted += 1
        self.node.get_logger().info(f'slider_status {list(status)} adopted from {source}')

    def close(self) -> None:
        """Destroy the publisher and the subscription."""
        self.node.destroy_subscription(self.sub)
        self.node.destroy_publisher(self.pub)
