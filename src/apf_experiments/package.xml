<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>apf_experiments</name>
  <version>0.1.0</version>
  <description>The in-process closed loop, random worlds, benchmark figures and the experiments library over the APF planner, the controller and the simulator.</description>
  <maintainer email="maintainers@apf-quadrotor.invalid">APF quadrotor maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>apf_msgs_py</exec_depend>
  <exec_depend>apf_planner</exec_depend>
  <exec_depend>quad_controller</exec_depend>
  <exec_depend>quad_sim</exec_depend>
  <exec_depend>apf_view</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
