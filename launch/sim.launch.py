"""Simulated closed loop of rcdpr_ros: sim_hardware, model_node, tension_allocator, pose_controller.

    ros2 launch rcdpr_ros sim.launch.py robot:=paper_4prpr namespace:=rig1

Launch arguments: ``robot`` (bundled name or YAML path), ``namespace`` (of every node) and
``params_file`` (default: the package's ``config/sim.yaml``). Every node also loads the package's
``config/control.yaml`` (the control nodes' parameters) first, so ``params_file`` overrides it.
Where ``launch_ros`` is not installed (pip/venv installs) use ``rcdpr sim``, which starts the same
processes.
"""
try:  # launch_ros exists in a ROS 2 install; keep this file importable (and testable) without it.
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
    from launch_ros.actions import Node
    from launch_ros.substitutions import FindPackageShare
    HAVE_LAUNCH_ROS = True
except ImportError:  # pragma: no cover - depends on the installation
    HAVE_LAUNCH_ROS = False

PACKAGE = 'rcdpr_ros'
#: The closed loop, in start order: the hardware (simulated) first, the controller last.
NODES = ('sim_hardware', 'model_node', 'tension_allocator', 'pose_controller')
#: Parameter file of model_node, tension_allocator and pose_controller (loaded before params_file).
CONTROL_PARAMS = 'control.yaml'
#: (name, default, description) of each launch argument; '' default of params_file = package file.
ARGUMENTS = (
    ('robot', 'lab_4prpr', 'Robot description: bundled name (lab_4prpr, paper_4prpr, paper_3rpr_1prpr, '
                           'paper_4rpr) or path to a robot YAML file.'),
    ('namespace', '', 'ROS namespace of every node (e.g. rig1).'),
    ('params_file', '', 'Parameter file for the nodes; empty: share/rcdpr_ros/config/sim.yaml.'),
)


def generate_launch_description():
    if not HAVE_LAUNCH_ROS:
        raise RuntimeError('launch_ros is not installed: use `rcdpr sim` instead')
    default_params = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', 'sim.yaml'])
    declared = []
    for name, default, description in ARGUMENTS:
        value = default_params if name == 'params_file' else default
        declared.append(DeclareLaunchArgument(name, default_value=value, description=description))
    robot = LaunchConfiguration('robot')
    control_params = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', CONTROL_PARAMS])
    nodes = [
        Node(package=PACKAGE, executable=name, name=name, namespace=LaunchConfiguration('namespace'),
             parameters=[control_params, LaunchConfiguration('params_file'), {'robot': robot}],
             output='screen', emulate_tty=True)
        for name in NODES
    ]
    return LaunchDescription(declared + nodes)
