"""ament_python package ebert_control (the root of the repository).

Console scripts are listed in ENTRY_POINTS; each exists only once its issue builds it.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ebert_control"

ENTRY_POINTS = [
    "hardware_bridge = ebert_control.nodes.hardware_bridge:main",
    "controller = ebert_control.nodes.controller:main",
    "sea_torque = ebert_control.nodes.sea_torque:main",
    "tau_z = ebert_control.nodes.tau_z:main",
    "imu_fusion = ebert_control.nodes.imu_fusion:main",
    "teleop = ebert_control.nodes.teleop:main",
    "joy_evdev = ebert_control.nodes.joy_evdev:main",
    "recorder = ebert_control.nodes.recorder:main",
    "state_publisher = ebert_control.nodes.state_publisher:main",
    "gait = ebert_control.nodes.gait:main",
    "ebert-modes = ebert_control.cli.modes:main",
    "ebert-bench = ebert_emulation.bench.cli:main",
    "ebert-up = ebert_control.cli.up:main",
    "ebert-analyze = ebert_control.cli.analyze:main",
    "ebert-sim = ebert_control.cli.sim:main",
    "ebert-bag = ebert_control.cli.bag:main",
    "ebert-identify = ebert_control.cli.identify:main",
    "ebert-commission = ebert_control.cli.commission:main",
    "foxglove = ebert_control.nodes.foxglove_bridge:main",
]

# bridge.yaml `transport` names (ebert_control/drives/transports.py); ebert_emulation adds `loopback`
TRANSPORTS = [
    "can = ebert_control.drives.canopen:CanOpenMaster",
    "ethercat = ebert_control.drives.ethercat:EtherCatMaster",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", sorted(glob("config/*.yaml") + glob("config/*.xml"))),
        ("share/" + PACKAGE + "/config/ros", sorted(glob("config/ros/*.yaml"))),
        ("share/" + PACKAGE + "/config/foxglove", sorted(glob("config/foxglove/*.json"))),
        ("share/" + PACKAGE + "/config/teleop", sorted(glob("config/teleop/*.yaml"))),
        ("share/" + PACKAGE + "/config/calibration", sorted(glob("config/calibration/*.yaml"))),
        ("share/" + PACKAGE + "/config/drives", sorted(glob("config/drives/*.eds") + glob("config/drives/*.dcf"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="eBert developers",
    maintainer_email="ebert-dev@example.org",
    description="eBert quadruped stack (nodes, control laws, modal analysis, simulation, analysis)",
    license="Apache-2.0",
    entry_points={"console_scripts": ENTRY_POINTS, "ebert_control.transports": TRANSPORTS},
)
