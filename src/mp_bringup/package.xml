<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mp_bringup</name>
  <version>0.1.0</version>
  <description>Marco Polo bringup: the marco_polo launcher, the in-process runner, the recorder node, bag reading and bag_summary, run reports and figures, the mission benchmark.</description>
  <maintainer email="marco-polo@example.com">Marco Polo team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- the launcher finds node executables as ros2 run does -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>mp_msgs_py</exec_depend>
  <!-- the in-process runner composes every stage; the launcher starts their nodes -->
  <exec_depend>mp_sim</exec_depend>
  <exec_depend>mp_tracker</exec_depend>
  <exec_depend>mp_planner</exec_depend>
  <exec_depend>mp_pursuit</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (PyPI): the recorder writes bags without rosbag2_py -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- the mission benchmark: intervals (scipy.stats), the bounds' geometry, progress bar,
       and a Dask distributed cluster as its executor (PyPI) -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
