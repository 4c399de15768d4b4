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
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
    from launch_ros.substitutions import FindPackageShare
    HAVE_LAUNCH_ROS = True
except ImportError:  # pragma: no cover - depends on the installation
    HAVE_LAUNCH_ROS = False

PACKAGE = 'rcdpr_ros'
#: Parameter file of model_node, tension_allocator and pose_controller (loaded before params_file).
CONTROL_PARAMS = 'control.yaml'
#: (name, default, description) of each launch argument; '' default of params_file = package file.
ARGUMENTS = (
    ('robot', '', 'Robot description: bundled name (lab_4prpr, paper_4prpr, paper_3rpr_1prpr, paper_4rpr) '
                  'or path to a robot YAML file; empty: the robot of the parameter files.'),
    ('namespace', '', 'ROS namespace of every node (e.g. rig1).'),
    ('params_file', '', 'Parameter file for the nodes; empty: share/rcdpr_ros/config/sim.yaml.'),
    ('use_sim_hardware', 'true', 'true: start the simulated rig; false: only the control nodes (real drivers).'),
)


def node_parameters(control_params: str, params_file: str, robot: str) -> list:
    """``parameters`` of every node: the control file, then the user file, then ``robot`` if given."""
    return [control_params, params_file] + ([{'robot': robot}] if robot else [])


def _nodes(context, *_args, **_kwargs) -> list:
    share = FindPackageShare(PACKAGE).perform(context)
    params_file = LaunchConfiguration('params_file').perform(context) or f'{share}/config/sim.yaml'
    robot = LaunchConfiguration('robot').perform(context).strip()
    use_sim = LaunchConfiguration('use_sim_hardware').perform(context).strip().lower()
    if use_sim not in ('true', 'false'):
        raise ValueError(f"use_sim_hardware: must be 'true' or 'false', got {use_sim!r}")
    names = NODES if use_sim == 'true' else CONTROL_NODES
    parameters = node_parameters(f'{share}/config/{CONTROL_PARAMS}', params_file, robot)
    namespace = LaunchConfiguration('namespace').perform(context)
    return [Node(package=PACKAGE, executable=name, name=name, namespace=namespace, parameters=parameters,
                 output='screen', emulate_tty=True)
            for name in names]


def generate_launch_description():
    if not HAVE_LAUNCH_ROS:
        raise RuntimeError('launch_ros is not installed: use `rcdpr sim` instead')
    declared = [DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in ARGUMENTS]
    return LaunchDescription(declared + [OpaqueFunction(function=_nodes)])
