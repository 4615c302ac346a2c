cmake_minimum_required(VERSION 3.8)
project(formation_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SampledReference.msg"
  "msg/FormationGoals.msg"
  "msg/NominalPath.msg"
  "msg/NominalPlan.msg"
  "msg/BSplineTrajectory.msg"
  "msg/PlanCheck.msg"
  "msg/TrajectorySet.msg"
  "msg/TrackingStatus.msg"
  "msg/VehicleState.msg"
  "msg/PlanStatus.msg"
  "msg/TeamHold.msg"
  "msg/DroneHealth.msg"
  "msg/TeamHealth.msg"
  "srv/SwitchFormation.srv"
  "srv/ListPatterns.srv"
  "srv/Takeoff.srv"
  "srv/TeamTakeoff.srv"
  "srv/TeamCommand.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
