"""ament_python package ebert_emulation: emulated hardware, rigs and benches of the eBert stack.

The entry points register what the product finds by name: the `loopback` transport of
bridge.yaml (group ebert_control.transports) and the emulated EtherCAT segment of
`ebert-up --emulated-segment` (ebert_control.segments).
"""
from setuptools import find_packages, setup

PACKAGE = "ebert_emulation"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools", "ebert_control"],
    zip_safe=True,
    maintainer="eBert developers",
    maintainer_email="ebert-dev@example.org",
    description="eBert's emulated hardware, rigs and benchmark harness",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["ebert-bench = ebert_emulation.bench.cli:main"],
        "ebert_control.transports": ["loopback = ebert_emulation.loopback:LoopbackTransport"],
        "ebert_control.segments": ["ethercat = ebert_emulation.drives.ecat_segment:EmulatedSegment"],
    },
)
