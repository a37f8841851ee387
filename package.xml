<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ptss_aftc</name>
  <version>0.1.0</version>
  <description>
    Adaptive fuzzy torque control (AFTC, Wang, Wang and Zhao 2012) for an electric load
    simulator, with a simulator of the load simulator and its actuator, loading tests
    recorded as rosbag2 bags, and reports.
  </description>
  <maintainer email="ptss-aftc@example.org">ptss_aftc developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package has its key here (test_packaging checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- robustness_study: dask.distributed (Debian/Ubuntu python3-distributed, which pulls
       python3-dask; with pip: dask[distributed]). -->
  <exec_depend>python3-distributed</exec_depend>
  <!-- rosbags (bags) is not in rosdep: install it with pip (docs/lab-setup.md), the
       tested range rosbags>=0.11.9,<0.12 (requirements.txt; bag_messages.ROSBAGS_TESTED). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- mcap and mcap-ros2-support (the tests' second bag reader) are not in rosdep: pip. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
