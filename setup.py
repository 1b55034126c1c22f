"""ament_python build script for quadftc_ros (works with colcon and with pip)."""

import importlib.util
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE_NAME = 'quadftc_ros'
HERE = Path(__file__).resolve().parent

# Load the executable table without importing the package (its deps may be absent at build).
_spec = importlib.util.spec_from_file_location(
    'entry_points', HERE / PACKAGE_NAME / 'entry_points.py')
_entry_points = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_entry_points)


def _config_data_files() -> list[tuple[str, list[str]]]:
    """Every file under config/ installed to share/quadftc_ros/config/... keeping subfolders."""
    data: dict[str, list[str]] = {}
    for path in sorted(glob('config/**/*', recursive=True)):
        if Path(path).is_file():
            target = str(Path('share', PACKAGE_NAME, Path(path).parent))
            data.setdefault(target, []).append(path)
    return sorted(data.items())


setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        *_config_data_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quadftc_ros developers',
    maintainer_email='quadftc@example.com',
    description='Fault-tolerant control and emergency landing of a quadcopter on ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'{name} = {target}'
            for name, target in {**_entry_points.NODE_EXECUTABLES,
                                 **_entry_points.CLI_EXECUTABLES}.items()
        ],
    },
)
