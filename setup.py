"""Build script for rcdpr_ros (ament_python under colcon, or pip into a virtual environment)."""
import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'rcdpr_ros'
HERE = Path(__file__).resolve().parent
# One version: package.xml is the source of truth.
VERSION = re.search(r'<version>([^<]+)</version>', (HERE / 'package.xml').read_text()).group(1)


def share(subdir: str, pattern: str) -> tuple:
    return (f'share/{PACKAGE}/{subdir}', sorted(glob(f'{subdir}/{pattern}')))


setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=['tests', 'tests.*', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        share('config', '*.yaml'),
        share('config/robots', '*.yaml'),
        share('config/dds', '*.xml'),
        share('launch', '*.launch.py'),
        share('msg_docs', '*.md'),
        share('rosdep', '*.yaml'),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML', 'matplotlib', 'qpsolvers', 'daqp', 'osqp',
                      'quadprog'],
    zip_safe=True,
    maintainer='rcdpr_ros maintainers',
    maintainer_email='maintainers@rcdpr-ros.invalid',
    description='ROS 2 node suite for reconfigurable cable-driven parallel robots.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rcdpr = rcdpr_ros.cli:main',
            'model_node = rcdpr_ros.ros.model_node:main',
            'tension_allocator = rcdpr_ros.ros.tension_allocator:main',
            'sim_hardware = rcdpr_ros.ros.sim_hardware:main',
            'pose_controller = rcdpr_ros.ros.pose_controller:main',
        ],
    },
)
