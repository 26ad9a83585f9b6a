"""ament_python build of vpr_technique_nodes for colcon workspaces (its executables are listed in setup.cfg)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vpr_technique_nodes"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    zip_safe=True,
    license="MIT",
)
