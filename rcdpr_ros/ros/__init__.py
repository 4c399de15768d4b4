"""rclpy node shells: convert messages, call :mod:`rcdpr_ros.core`, publish."""
