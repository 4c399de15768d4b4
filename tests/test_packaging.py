"""Packaging: package.xml, setup.py and the rosdep keys agree."""
import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def exec_depends() -> list:
    return [e.text for e in ET.parse(ROOT / 'package.xml').getroot().findall('exec_depend')]


def test_package_xml_is_format_3_and_names_the_runtime_dependencies():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3' and root.findtext('name') == 'rcdpr_ros'
    assert root.find('export').findtext('build_type') == 'ament_python'
    deps = set(exec_depends())
    assert {'rclpy', 'std_msgs', 'geometry_msgs', 'sensor_msgs', 'visualization_msgs', 'diagnostic_msgs',
            'python3-numpy', 'python3-scipy'} <= deps
    assert {'python3-qpsolvers-pip', 'python3-daqp-pip', 'python3-osqp-pip'} <= deps


def test_every_pip_key_of_package_xml_is_defined_in_the_shipped_rosdep_file():
    keys = yaml.safe_load((ROOT / 'rosdep' / 'rcdpr_ros.yaml').read_text())
    for dep in exec_depends():
        if dep.endswith('-pip'):
            assert dep in keys, dep
            for distro in ('ubuntu', 'debian'):
                packages = keys[dep][distro]['pip']['packages']
                assert packages == [dep[len('python3-'):-len('-pip')]], (dep, distro, packages)


def test_setup_py_installs_the_data_files_and_requires_what_the_code_imports():
    source = (ROOT / 'setup.py').read_text()
    for folder in ('config', 'config/robots', 'config/dds', 'launch', 'msg_docs', 'rosdep'):
        assert re.search(rf"share\('{folder}',", source), folder
    tree = ast.parse(source)
    requires = next(kw.value for node in ast.walk(tree) if isinstance(node, ast.Call)
                    for kw in node.keywords if kw.arg == 'install_requires')
    names = {elt.value for elt in requires.elts}
    assert {'numpy', 'scipy', 'PyYAML', 'matplotlib', 'qpsolvers', 'daqp', 'osqp', 'quadprog'} <= names
    version = ET.parse(ROOT / 'package.xml').getroot().findtext('version')
    assert re.fullmatch(r'\d+\.\d+\.\d+', version)


def test_control_yaml_lists_declared_parameters_with_their_built_in_defaults():
    import importlib
    import math
    from rcdpr_ros.core.robot import load_robot
    robot = load_robot('lab_4prpr')
    data = yaml.safe_load((ROOT / 'config' / 'control.yaml').read_text())
    for node in ('model_node', 'tension_allocator', 'pose_controller'):
        specs = {s.name: s for s in importlib.import_module(f'rcdpr_ros.ros.{node}').parameter_specs(robot)}
        values = {**data['/**']['ros__parameters'], **data[f'/**/{node}']['ros__parameters']}
        shared = set(data['/**']['ros__parameters'])
        for name, value in values.items():
            if name not in specs:
                assert name in shared, (node, name)   # shared values a node does not declare are ignored
                continue
            default = specs[name].default
            if isinstance(default, float):
                assert math.isclose(value, default), (node, name, value, default)
            else:
                assert (list(value) if isinstance(value, list) else value) == \
                    (list(default) if isinstance(default, (list, tuple)) else default), (node, name)
