<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctramp_viewer</name>
  <version>0.1.0</version>
  <description>Live web viewer of the team's maps, predictions, plans and radio links, and the CTrAMP draw-a-trajectory retrieval and what-if page (thesis 4.3.3).</description>
  <maintainer email="dev@ctramp-ros.invalid">CTrAMP-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ctramp_msgs</exec_depend>
  <exec_depend>ctramp_common</exec_depend>
  <exec_depend>ctramp_inference</exec_depend>
  <exec_depend>ctramp_sim</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-fastapi</exec_depend>
  <exec_depend>python3-starlette</exec_depend>
  <exec_depend>python3-uvicorn</exec_depend>
  <exec_depend>python3-websockets</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-httpx2-pip</test_depend>
  <test_depend>python3-playwright-pip</test_depend>
  <test_depend>chromium</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
