"""Numerical core of rcdpr_ros: pure numpy/scipy, no ROS imports (a test enforces it)."""
