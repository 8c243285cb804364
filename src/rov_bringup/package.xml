<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypelocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ROV experiments, rosbag2-compatible MCAP recording, batch sweeps and analysis.</description>
  <maintainer email="dev@rov-ptsmc.example">ROV toolkit developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rov_description</exec_depend>
  <exec_depend>rov_sim</exec_depend>
  <exec_depend>rov_control</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-setproctitle</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
