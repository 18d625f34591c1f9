cmake_minimum_required(VERSION 3.21)
project(lfd_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/InitialCondition.msg"
  "msg/EpisodeEvent.msg"
  "msg/Decision.msg"
  "msg/CritiqueRange.msg"
  "msg/Critique.msg"
  "msg/MemoryStatus.msg"
  "msg/DemonstrationEvent.msg"
  "msg/Approval.msg"
  "msg/EpisodeRecord.msg"
  "srv/Reset.srv"
  "srv/ApplyCritique.srv"
  "srv/Critique.srv"
  "srv/ListEpisodes.srv"
  "srv/GetEpisode.srv"
  "srv/Approve.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs nav_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
