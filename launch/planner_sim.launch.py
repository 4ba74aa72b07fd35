"""Start the simulated arm and the planner node (a full ROS 2 Jazzy install with launch_ros).

``ros2 launch manip_planner planner_sim.launch.py [namespace:=/arm1] [goal_topic:=/clicked_point]
[log_directory:=DIR] [joint_limits:=FILE] [autostart:=false]``

Both nodes read their parameters from this package's ``config/`` (``sim_arm.yaml``,
``planner.yaml``) and run in ``namespace`` (default: the root namespace), where every name
of theirs resolves: ``<ns>/joint_states``, ``<ns>/goal_point``,
``<ns>/joint_trajectory_controller/joint_trajectory``, ``<ns>/planner_node/plan``. Launch
it once per arm with different namespaces to run two arms on one domain. ``goal_topic``
remaps the planner's ``goal_point`` (e.g. to RViz's ``/clicked_point``). planner_node is a
lifecycle node: it configures and activates itself unless ``autostart:=false``, when it waits
unconfigured for ``ros2 lifecycle set <ns>/planner_node configure`` / ``activate`` (or a
lifecycle manager).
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
    namespace = LaunchConfiguration("namespace")
    goal_topic = LaunchConfiguration("goal_topic")
    log_directory = LaunchConfiguration("log_directory")
    joint_limits = LaunchConfiguration("joint_limits")
    autostart = LaunchConfiguration("autostart")
    ros_home = os.environ.get("ROS_HOME") or os.path.join("~", ".ros")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Namespace of both nodes, e.g. /arm1."),
            DeclareLaunchArgument(
                "goal_topic",
                default_value="goal_point",
                description="Topic the planner takes goal points (PointStamped) from (relative = in the namespace).",
            ),
            DeclareLaunchArgument(
                "log_directory",
                default_value=os.path.join(ros_home, "manip_planner", "logs"),
                description="Directory of the planner's MCAP run logs ($ROS_HOME/manip_planner/logs).",
            ),
            DeclareLaunchArgument(
                "joint_limits",
                default_value="",
                description="MoveIt joint_limits.yaml for planner and arm; empty = the file shipped for the robot.",
            ),
            DeclareLaunchArgument(
                "autostart",
                default_value="true",
                description="planner_node configures and activates itself (false: wait for lifecycle transitions).",
            ),
            Node(
                package="manip_planner",
                executable="sim_arm",
                name="sim_arm",
                namespace=namespace,
                output="screen",
                parameters=[os.path.join(share, "config", "sim_arm.yaml"), {"joint_limits": joint_limits}],
            ),
            Node(
                package="manip_planner",
                executable="planner_node",
                name="planner_node",
                namespace=namespace,
                output="screen",
                parameters=[
                    os.path.join(share, "config", "planner.yaml"),
                    {"log_directory": log_directory, "joint_limits": joint_limits, "autostart": autostart},
                ],
                remappings=[("goal_point", goal_topic)],
            ),
        ]
    )
