"""rcdpr_ros: ROS 2 node suite for reconfigurable cable-driven parallel robots.

``rcdpr_ros.core`` is the numerical core (numpy/scipy only, never rclpy); ``rcdpr_ros.ros`` holds the
thin rclpy node shells and the one module that converts messages to arrays.
"""
