"""Start the simulated arm and the planner node (a full ROS 2 Jazzy install with launch_ros).

``ros2 launch manip_planner planner_sim.launch.py [goal_topic:=/clicked_point] [log_directory:=DIR]``

Both nodes read their parameters from this package's ``config/`` (``sim_arm.yaml``,
``planner.yaml``); ``goal_topic`` remaps the planner's ``/goal_point`` (e.g. to RViz's
``/clicked_point``).
"""


def generate_launch_description():
    """The launch description: sim_arm and planner_node with the packaged parameter files."""
    # Imported here so that the package (and its tests) work without launch installed.
    import os

    from ament_index_python.packages import get_package_share_directory
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from launch import LaunchDescription

    share = get_package_share_directory("manip_planner")
    goal_topic = LaunchConfiguration("goal_topic")
    log_directory = LaunchConfiguration("log_directory")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "goal_topic",
                default_value="/goal_point",
                description="Topic the planner takes goal points (PointStamped) from.",
            ),
            DeclareLaunchArgument(
                "log_directory",
                default_value="~/.ros/manip_planner/logs",
                description="Directory of the planner's MCAP run logs.",
            ),
            Node(
                package="manip_planner",
                executable="sim_arm",
                name="sim_arm",
                output="screen",
                parameters=[os.path.join(share, "config", "sim_arm.yaml")],
            ),
            Node(
                package="manip_planner",
                executable="planner_node",
                name="planner_node",
                output="screen",
                parameters=[os.path.join(share, "config", "planner.yaml"), {"log_directory": log_directory}],
                remappings=[("/goal_point", goal_topic)],
            ),
        ]
    )
