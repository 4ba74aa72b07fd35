# Parameters of sim_arm (ros2 run manip_planner sim_arm --ros-args --params-file <this file>).
# The kinematic stand-in for a UR10 with ros2_control mock hardware and joint_trajectory_controller.
sim_arm:
  ros__parameters:
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint,
                  wrist_3_joint]
    # Start configuration, rad: the paper's nearly singular UR10 start (elbow straight, wrist
    # nearly singular; manip_planner.scenarios.UR10_SINGULAR_START).
    initial_positions: [0.0, -1.2, 0.001, -1.2, 0.001, 0.0]
    publish_rate: 100.0            # Hz, /joint_states
    trajectory_topic: joint_trajectory_controller/joint_trajectory   # relative: in the node's namespace
    # action_name: joint_trajectory_controller/follow_joint_trajectory   # serve FollowJointTrajectory; "" (default) = topic only
    # speed_factor: 1.0            # fault: fraction of the commanded speed (< 1: a lagging arm)
    # stall_after: -1.0            # fault: s into each trajectory after which the arm stops (-1: never)
    # robot_urdf: /path/to/robot.urdf   # default: the UR10 of example-robot-data (joint limits)
