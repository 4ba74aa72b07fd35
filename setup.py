"""ament_python package definition for manip_planner."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "manip_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["manip_planner", "manip_planner.*", "msg_adapters", "msg_adapters.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.srdf")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="manip_planner maintainers",
    maintainer_email="maintainers@manip-planner.dev",
    description="Singularity-aware GP trajectory planner for robot arms (GTSAM, iSAM2).",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "manip-plan = manip_planner.cli.main:main",
            "planner_node = manip_planner.ros.planner_node:main",
            "sim_arm = manip_planner.ros.sim_arm:main",
            "replay = manip_planner.ros.replay:main",
            "demo = manip_planner.ros.demo:main",
        ],
    },
)
