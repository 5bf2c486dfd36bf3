"""colcon's ament_python build runs `setup.py`; the metadata is in pyproject.toml (the license
in setup.cfg), the ROS layout in setup.cfg."""
from setuptools import setup

setup()
