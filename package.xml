<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rcdpr_ros</name>
  <version>0.1.0</version>
  <description>
    ROS 2 node suite for reconfigurable cable-driven parallel robots (r-CDPRs, cables whose exit
    points ride on actuated sliders): SE(2) kinematics, wrench Jacobians, available wrench set,
    real-time tension/slider-force allocation, and a simulated rig behind the same topic contract.
  </description>
  <maintainer email="maintainers@rcdpr-ros.invalid">rcdpr_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- QP solvers: pip-only. Their rosdep keys are in rosdep/rcdpr_ros.yaml (see README). -->
  <exec_depend>python3-qpsolvers-pip</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-daqp-pip</exec_depend>
  <exec_depend>python3-quadprog-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
