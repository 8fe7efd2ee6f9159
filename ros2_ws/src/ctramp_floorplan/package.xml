<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctramp_floorplan</name>
  <version>0.1.0</version>
  <description>The Shrestha et al. (ICRA 2019) baseline VAE on 2D floor plans: procedural office plans, a KTH floor-plan XML loader, 2D LiDAR frontier exploration, 256x256 frontier crops, training and the ctramp-benchmark-2d evaluation. Pure numpy/torch/OpenCV, no rclpy.</description>
  <maintainer email="dev@ctramp-ros.invalid">CTrAMP-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ctramp_common</exec_depend>
  <exec_depend>ctramp_inference</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
