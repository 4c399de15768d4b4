"""The numerical core must never import rclpy (it runs without ROS, e.g. in analysis scripts)."""
import ast
import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[1] / 'rcdpr_ros' / 'core'


def test_core_sources_have_no_ros_imports():
    offenders = []
    for path in sorted(CORE.rglob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f'{path.name}: {n}' for n in names
                          if n.split('.')[0] in {'rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs',
                                                 'sensor_msgs', 'visualization_msgs', 'diagnostic_msgs'}]
    assert offenders == [], offenders
    assert len(list(CORE.rglob('*.py'))) >= 2


def test_importing_core_does_not_load_rclpy():
    code = ('import sys, pkgutil, importlib, rcdpr_ros.core as c\n'
            'for m in pkgutil.iter_modules(c.__path__):\n'
            '    importlib.import_module("rcdpr_ros.core." + m.name)\n'
            'print("rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == 'False'
