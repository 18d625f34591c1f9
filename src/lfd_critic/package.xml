<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lfd_critic</name>
  <version>0.1.0</version>
  <description>The teacher's critique of learning by demonstration with critique: episodes as the critic saw them, labelled time ranges mapped onto the learner's steps, a log, drawings, an automated critic and a person's command-line tools.</description>
  <maintainer email="lfd@example.com">lfd maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>lfd_learner</exec_depend>
  <exec_depend>lfd_sim</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
