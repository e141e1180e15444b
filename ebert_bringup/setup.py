"""ament_python package ebert_bringup: installs the launch files into share/ebert_bringup/launch."""
from glob import glob

from setuptools import setup

PACKAGE = "ebert_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="eBert developers",
    maintainer_email="ebert-dev@example.org",
    description="Launch files of the eBert stack",
    license="Apache-2.0",
)
