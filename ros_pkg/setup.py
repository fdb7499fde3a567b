from glob import glob

from setuptools import find_packages, setup

PACKAGE = "brake_squeal"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/params", glob("params/*.yaml") + glob("params/*.csv")),
        (f"share/{PACKAGE}/params/schedules", glob("params/schedules/*.yaml")),
        (f"share/{PACKAGE}/params/studies", glob("params/studies/*.yaml")),
        (f"share/{PACKAGE}/foxglove", glob("foxglove/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="brake_squeal developers",
    maintainer_email="brake-squeal@example.com",
    description="Real-time ROS 2 simulation of a fitted 2-DoF disc-brake squeal model",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "brake-squeal = brake_squeal.cli:main",
            "brake_squeal_node = brake_squeal.ros.node:main",
            "brake_squeal_lifecycle_node = brake_squeal.ros.node:main_managed",
        ],
    },
)
