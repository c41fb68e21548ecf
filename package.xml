<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sganvo_ros</name>
  <version>0.1.0</version>
  <description>
    SGANVO for ROS 2: unsupervised stereo visual odometry and depth from stacked
    generative adversarial networks, with a stateful VO node, an offline trainer on
    ROS 2 bags and the KITTI evaluation metrics.
  </description>
  <maintainer email="sganvo-ros@example.com">sganvo_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every ROS package that sganvo_ros/ imports; test/test_package_manifest.py keeps this
       list and the imports equal. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- Optional at run time: without it vo_node warns once and broadcasts no TF. -->
  <exec_depend>tf2_ros</exec_depend>

  <!-- Python libraries, by the keys of rosdistro's rosdep/python.yaml (docs/install.md says
       where each was checked). python3-torch is the system torch, older than the 2.13.0 of
       requirements.txt; python3-rosbags-pip is a pip key, which rosdep on Ubuntu 24.04 runs
       only with pip set to break system packages. tensorboard, used by sganvo-train alone,
       has no key here: it comes from requirements.txt. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>ament_index_python</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-ruamel.yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
