cmake_minimum_required(VERSION 3.8)
project(manip_planner_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/PlanTrajectory.srv"
  "action/PlanTrajectory.action"
  "msg/Obstacle.msg"
  "msg/ObstacleArray.msg"
  DEPENDENCIES sensor_msgs geometry_msgs trajectory_msgs shape_msgs std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
