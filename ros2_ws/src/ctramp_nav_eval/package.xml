<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctramp_nav_eval</name>
  <version>0.1.0</version>
  <description>Closed-loop experiments, headless and in-process (no DDS): goal reaching and team exploration with predicted maps against no prediction and against map sharing (ctramp-nav-eval).</description>
  <maintainer email="dev@ctramp-ros.invalid">CTrAMP-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ctramp_common</exec_depend>
  <exec_depend>ctramp_sim</exec_depend>
  <exec_depend>ctramp_mapping</exec_depend>
  <exec_depend>ctramp_navigation</exec_depend>
  <exec_depend>ctramp_relay</exec_depend>
  <exec_depend>ctramp_inference</exec_depend>
  <exec_depend>ctramp_datasets</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
