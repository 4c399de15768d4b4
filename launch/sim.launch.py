"""Closed loop of rcdpr_ros: sim_hardware (or your drivers), model_node, tension_allocator, pose_controller.

    ros2 launch rcdpr_ros sim.launch.py robot:=paper_4prpr namespace:=rig1
    ros2 launch rcdpr_ros sim.launch.py use_sim_hardware:=false params_file:=/path/to/rig.yaml

Launch arguments:

``robot``
    Bundled robot name or robot YAML path. Empty (the default): the ``robot`` of the parameter files
    (``lab_4prpr`` in the package's ``config/sim.yaml``), so a ``params_file`` naming your rig is not
    overridden.
``namespace``
    ROS namespace of every node.
``params_file``
    Parameter file of the nodes (default: the package's ``config/sim.yaml``). Every node loads the
    package's ``config/control.yaml`` (the control nodes' parameters) first, so ``params_file``
    overrides it.
``use_sim_hardware``
    ``true`` (default) starts the simulated rig; ``false`` starts only the control nodes, for real
    winch and slider drivers that honour the topic contract in ``msg_docs/``.
``enclave``
    SROS2 enclave of every node (passed as ``--enclave``; e.g. ``/rcdpr``), for a keystore made with
    ``ros2 security`` (see ``msg_docs/security.md``). Empty (default): no enclave.
``localhost``
    ``true`` (default): DDS discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``),
    right for a simulation; ``false``: the environment's settings (a rig on a network).

Bring-up order (``sim_hardware`` and ``tension_allocator`` are managed nodes, started with
``autostart: false`` and driven by this file): the rig is configured and activated first and sits in
its safe hold; only when it reports ``active`` is the allocator configured, and only when the allocator
is ``inactive`` (its topics exist, it has seen the rig) is it activated. So nothing can command the rig
before it holds. With ``use_sim_hardware:=false`` the allocator is brought up as soon as it starts: the
real driver is expected to be up (and in its own hold) already.

Where ``launch_ros`` is not installed (pip/venv installs) use ``rcdpr sim``, which starts the same
processes in the same way.

Stopping: a terminal Ctrl-C sends SIGINT to launch and to every node (one process group), and launch
then forwards a SIGINT of its own (SIGTERM after ``sigterm_timeout``, SIGKILL after ``sigkill_timeout``,
5 s each by default). Every node takes the first SIGINT as its stop and absorbs the ones that follow
(``rcdpr_ros.ros.node_main``), so all of them end with exit code 0.
"""
from rcdpr_ros.launcher import CONTROL_NODES, NODES

try:  # launch_ros exists in a ROS 2 install; keep this file importable (and testable) without it.
    from launch import LaunchDescription
    from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler,
                                SetEnvironmentVariable)
    from launch.events import matches_action
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import LifecycleNode, Node
    from launch_ros.event_handlers import OnStateTransition
    from launch_ros.events.lifecycle import ChangeState
    from launch_ros.substitutions import FindPackageShare
    from lifecycle_msgs.msg import Transition
    HAVE_LAUNCH_ROS = True
except ImportError:  # pragma: no cover - depends on the installation
    HAVE_LAUNCH_ROS = False

PACKAGE = 'rcdpr_ros'
#: Managed (lifecycle) nodes, in bring-up order: the rig (in its hold) before the allocator.
MANAGED = ('sim_hardware', 'tension_allocator')
#: Parameter file of model_node, tension_allocator and pose_controller (loaded before params_file).
CONTROL_PARAMS = 'control.yaml'
#: (name, default, description) of each launch argument; '' default of params_file = package file.
ARGUMENTS = (
    ('robot', '', 'Robot description: bundled name (lab_4prpr, paper_4prpr, paper_3rpr_1prpr, paper_4rpr) '
                  'or path to a robot YAML file; empty: the robot of the parameter files.'),
    ('namespace', '', 'ROS namespace of every node (e.g. rig1).'),
    ('params_file', '', 'Parameter file for the nodes; empty: share/rcdpr_ros/config/sim.yaml.'),
    ('use_sim_hardware', 'true', 'true: start the simulated rig; false: only the control nodes (real drivers).'),
    ('enclave', '', 'SROS2 enclave of every node (passed as --enclave, e.g. /rcdpr); empty: none.'),
    ('localhost', 'true', 'true: DDS discovery on this machine only (simulation); false: the environment\'s.'),
)


def node_parameters(control_params: str, params_file: str, robot: str) -> list:
    """``parameters`` of every node: the control file, then the user file, then ``robot`` if given."""
    return [control_params, params_file] + ([{'robot': robot}] if robot else [])


def ros_arguments(enclave: str) -> list:
    """``ros_arguments`` of every node: ``--enclave <enclave>`` when one is given."""
    enclave = enclave.strip()
    if enclave and not enclave.startswith('/'):
        raise ValueError(f"enclave: must be an absolute enclave path such as '/rcdpr', got {enclave!r}")
    return ['--enclave', enclave] if enclave else []


def _flag(context, name: str) -> bool:
    value = LaunchConfiguration(name).perform(context).strip().lower()
    if value not in ('true', 'false'):
        raise ValueError(f"{name}: must be 'true' or 'false', got {value!r}")
    return value == 'true'


def _transition(node, transition_id: int):
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node), transition_id=transition_id))


def _when(node, start_state: str, goal_state: str, then) -> 'RegisterEventHandler':
    """Run ``then`` when ``node`` goes from ``start_state`` to ``goal_state`` (only then: a later
    ``ros2 lifecycle set ... deactivate`` is not undone by this file)."""
    return RegisterEventHandler(OnStateTransition(target_lifecycle_node=node, start_state=start_state,
                                                  goal_state=goal_state, entities=[then]))


def _nodes(context, *_args, **_kwargs) -> list:
    share = FindPackageShare(PACKAGE).perform(context)
    params_file = LaunchConfiguration('params_file').perform(context) or f'{share}/config/sim.yaml'
    robot = LaunchConfiguration('robot').perform(context).strip()
    use_sim = _flag(context, 'use_sim_hardware')
    names = NODES if use_sim else CONTROL_NODES
    parameters = node_parameters(f'{share}/config/{CONTROL_PARAMS}', params_file, robot)
    namespace = LaunchConfiguration('namespace').perform(context)
    args = ros_arguments(LaunchConfiguration('enclave').perform(context))
    actions, managed = [], {}
    for name in names:
        if name in MANAGED:
            node = LifecycleNode(package=PACKAGE, executable=name, name=name, namespace=namespace,
                                 parameters=parameters + [{'autostart': False}], ros_arguments=args,
                                 output='screen', emulate_tty=True)
            managed[name] = node
        else:
            node = Node(package=PACKAGE, executable=name, name=name, namespace=namespace, parameters=parameters,
                        ros_arguments=args, output='screen', emulate_tty=True)
        actions.append(node)
    alloc = managed['tension_allocator']
    # handlers first, then the events that start the chain
    actions.append(_when(alloc, 'configuring', 'inactive', _transition(alloc, Transition.TRANSITION_ACTIVATE)))
    if use_sim:
        rig = managed['sim_hardware']
        # rig: configure -> (inactive) activate -> (active) allocator configure
        actions += [_when(rig, 'configuring', 'inactive', _transition(rig, Transition.TRANSITION_ACTIVATE)),
                    _when(rig, 'activating', 'active', _transition(alloc, Transition.TRANSITION_CONFIGURE)),
                    _transition(rig, Transition.TRANSITION_CONFIGURE)]
    else:
        actions.append(_transition(alloc, Transition.TRANSITION_CONFIGURE))
    if _flag(context, 'localhost'):
        actions.insert(0, SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
    return actions


def generate_launch_description():
    if not HAVE_LAUNCH_ROS:
        raise RuntimeError('launch_ros is not installed: use `rcdpr sim` instead')
    declared = [DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in ARGUMENTS]
    return LaunchDescription(declared + [OpaqueFunction(function=_nodes)])
