<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lfd_experiment</name>
  <version>0.1.0</version>
  <description>The paper's protocol end to end: demonstrations, critique rounds, tests, report; through the ROS graph in lockstep or headless.</description>
  <maintainer email="lfd@example.com">lfd maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>lfd_learner</exec_depend>
  <exec_depend>lfd_sim</exec_depend>
  <exec_depend>lfd_critic</exec_depend>
  <exec_depend>lfd_bag</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
