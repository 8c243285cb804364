<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypelocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_description</name>
  <version>0.1.0</version>
  <description>ROV vehicle parameter files (BlueROV2 Heavy), URDF, and the Fossen model math of the paper's eqs. (1)-(7).</description>
  <maintainer email="dev@rov-ptsmc.example">ROV toolkit developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
