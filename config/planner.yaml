# Parameters of planner_node (ros2 run manip_planner planner_node --ros-args --params-file <this file>).
# `ros2 param describe /planner_node <name>` gives each parameter's unit and range; all can be
# changed at run time (`ros2 param set`) except those marked read-only, and apply to the next plan.
# Floating-point values need a decimal point. The planner values below are the defaults of
# manip_planner.config.PlannerConfig (a test keeps them equal); the commented ones are the
# finer settings, at their defaults when left out.
planner_node:
  ros__parameters:
    # --- robot -------------------------------------------------------------------------------
    robot_description: ""          # URDF XML (robot_state_publisher convention); wins over robot_urdf
    robot_urdf: ""                 # URDF path; both empty = the UR10 of example-robot-data
    robot_description_topic: ""    # read-only; e.g. /robot_description (std_msgs/String, transient local)
    base_frame: base_link          # planning frame; goals/obstacles also in any URDF link, world_frame or tf
    tool_frame: tool0
    joint_names: []                # [] = every 1-DOF joint on the base-to-tool chain
    joint_limits: ""               # MoveIt joint_limits.yaml merged over the URDF's; "" = config/joint_limits_<robot>.yaml
    link_capsules: ""              # collision-capsule overrides, YAML: "{forearm_link: {radius: 0.07}, wrist_3_link: {disabled: true}}"
    # --- obstacles (base frame, m): one YAML flow mapping per entry ------------------------------
    # e.g. ["{type: box, name: table, center: [0.75, -0.15, 0.85], size: [0.6, 1.0, 0.05]}",
    #       "{type: sphere, center: [0.5, 0.2, 0.6], radius: 0.1}",
    #       "{type: cylinder, center: [0.4, -0.4, 0.3], radius: 0.05, length: 0.6}"]
    obstacles: []
    # --- goal frames: a fixed world frame outside the URDF (tf world_frame -> base_frame) -------
    world_frame: ""                # "" = none; must not be a link of the URDF (those come from the URDF)
    world_to_base_translation: [0.0, 0.0, 0.0]    # m, base origin in world_frame
    world_to_base_rotation: [0.0, 0.0, 0.0, 1.0]  # quaternion [x, y, z, w] of the base in world_frame
    goal_pose_orientation: true    # goal_pose (PoseStamped) goals also constrain the tool orientation
    # tf2_timeout: 0.1             # s, wait for a tf frame (only when tf2_ros is installed)
    # --- GP trajectory and factor graph (METHOD.md section 5) -----------------------------------
    n_support: 10                  # support intervals N
    n_interp: 4                    # interpolated states per interval
    duration: 2.0                  # s, default trajectory duration
    qc: 1000.0                     # Q_c = qc I, (rad/s^2)^2 s
    sigma_singularity: 0.01        # sigma_S (Sigma_S = 1e-4)
    sigma_obstacle: 0.03162277660168379   # m (Sigma_obs = 1e-3)
    epsilon: 0.05                  # m, collision safety distance
    solver: lm                     # lm | gn | dogleg | gtsam_lm
    max_iterations: 30             # per continuation stage
    # singularity_continuation: [1.0, 0.1]
    # singularity_huber: 0.3
    # singularity_skip_intervals: 2
    # sigma_goal: 0.0001             # m
    # sigma_goal_orientation: 0.001  # rad
    # sigma_start: 0.000001
    # sigma_end_velocity: 0.0001     # rad/s
    # sigma_limits: 0.01
    # joint_limit_margin: 0.05       # rad
    # velocity_limit_margin: 0.05
    # velocity_limit_scale: 1.0
    # manipulability: full           # full | translation
    # lambda_floor: 0.000001
    # relative_error_tol: 0.01
    # goal_tolerance: 0.001          # m
    # goal_orientation_tolerance: 0.01  # rad
    # allowed_planning_time: 5.0    # s, planning deadline (status timeout past it)
    # sigma_acceleration_limits: 0.1   # rad/s^2
    # acceleration_limit_margin: 0.02
    # feasibility_rounds: 3
    # feasibility_penalty_growth: 10.0
    # self_collision: true          # self-collision hinges and check (capsules of non-adjacent links)
    # self_collision_margin: 0.01   # m, safety distance of the self-collision hinge
    # initializations: 2            # singularity-aware solves from different end configurations (1 = nearest only)
    # initialization_seeds: 16      # IK seeds of the search for other end configurations
    # initialization_gain: 1.25     # solved when its initial line's mean lambda is this multiple of the nearest's
    # initialization_search_below: 0.7   # searched only below this share of lambda_max (or after a failure)
    # initialization_search_end_below: 0.8   # ... or when its initial end configuration is below it
    # --- node ----------------------------------------------------------------------------------
    autostart: true                # read-only; false = start unconfigured, wait for lifecycle transitions
    sample_rate: 100.0             # Hz, points of the published trajectory
    # log_directory: ~/.ros/manip_planner/logs   # MCAP run logs; "" = none; default $ROS_HOME/manip_planner/logs
    joint_state_timeout: 1.0       # s; an older joint state is stale (0 = never)
    trajectory_topic: joint_trajectory_controller/joint_trajectory   # read-only; relative = in the node's namespace
    replan_during_execution: true  # iSAM2 update for goals arriving during execution
    replan_max_state_age: 0.03     # s; an older joint state is not pinned into an iSAM2 replan (batch instead)
    future_stamp_tolerance: 0.1    # s; a joint state stamped further ahead of the clock is refused
    allowed_planning_time: 5.0     # s; a plan still running 0.2 s later is stopped ('timeout'); per request too
    # --- execution (msg_adapters/execution_params.py) --------------------------------------------
    execution_mode: auto           # auto (FollowJointTrajectory when its server is discovered, else the topic) | action | topic
    follow_joint_trajectory_action: joint_trajectory_controller/follow_joint_trajectory   # read-only; relative
    execution_path_tolerance: 0.1  # rad, joint error from the trajectory while it runs (also the goal's path_tolerance)
    execution_latency_tolerance: 0.1   # s the controller may start late (delivery) before that counts as tracking error
    execution_goal_tolerance: 0.01  # rad, joint error from the last point at the end (also the goal's goal_tolerance)
    execution_goal_time_tolerance: 0.5   # s the goal may be reached late (also the goal's goal_time_tolerance)
    execution_stall_window: 0.5    # s; moving less than execution_stall_motion over it while the plan moves = stalled
    execution_stall_motion: 0.001  # rad
    execution_feedback_timeout: 0.5   # s without joint states while a trajectory runs = no_feedback
    execution_cancel_on_error: true   # cancel the action goal on tracking_error / stalled / goal_not_reached / no_feedback
