<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lfd_bag</name>
  <version>0.1.0</version>
  <description>rosbag2-compatible (MCAP, metadata version 9) recording, offline reading and replay of the graph's topics.</description>
  <maintainer email="lfd@example.com">lfd maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <!-- offline.py: the learner's own code, and the parameter file reader of the headless runs. -->
  <exec_depend>lfd_learner</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap (the Python MCAP library) comes from PyPI through the workspace's requirements.txt. -->

  <test_depend>nav_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
