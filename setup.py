"""ament_python package definition for manip_planner.

The ROS message conversions live in the top-level source folder ``msg_adapters/`` and
are the subpackage ``manip_planner.msg_adapters`` through the committed symlink
``manip_planner/msg_adapters -> ../msg_adapters``, so nothing but ``manip_planner`` lands
at the top level of site-packages (``colcon build``, ``pip install .``) and an editable
install (``pip install -e .``, which puts the source tree on ``sys.path``) imports the
same ``manip_planner.msg_adapters``. (A ``package_dir`` mapping would do for a regular
install but is ignored by setuptools' ``develop`` editable mode.)
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "manip_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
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
            "manip-plan = manip_planner.cli.main:console_main",
            "planner_node = manip_planner.ros.planner_node:main",
            "sim_arm = manip_planner.ros.sim_arm:main",
            "replay = manip_planner.ros.replay:main",
            "reindex = manip_planner.ros.reindex:main",
            "demo = manip_planner.ros.demo:main",
        ],
    },
)
