<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- The ROS 2 face of the project, for colcon and rosdep. pyproject.toml is the source of the
     Python metadata and the console scripts; the name, version, description and license here
     must equal its, the license setup.cfg's (tests/test_colcon_package.py checks). -->
<package format="3">
  <name>pidoc_ros</name>
  <version>0.1.0</version>
  <description>PIDOC (physics-informed deep operator control) of a van der Pol circuit, as ROS 2 nodes</description>
  <maintainer email="maintainers@users.noreply.pidocros.example">pidoc_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- setup.py runs under colcon's own Python; 65 is the oldest setuptools the build is
       tested with (tests/test_colcon_package.py; Ubuntu 24.04 ships 68.1.2) -->
  <buildtool_depend version_gte="65">python3-setuptools</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <!-- the flow control (pidoc_ros/ros/flow.py) is Fast DDS's, with its profile fastdds.xml -->
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- Installed with pip instead (scripts/setup-venv, or `pip install torch==2.13.0
       threadpoolctl rosbags`): torch is pinned to 2.13.0, which no distribution ships, and
       neither rosdep key fits: python3-torch names the distribution's own, older build, which
       Ubuntu 24.04 (Jazzy's platform) does not have, and python3-pytorch-pip is marked
       end-of-life; threadpoolctl and rosbags have no rosdep key. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
