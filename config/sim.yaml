# Parameters of the simulated closed loop: `rcdpr sim` and `ros2 launch rcdpr_ros sim.launch.py`.
#
# `/**:` applies to every node (the robot they all share); `/**/<node>:` to one node in any
# namespace. `rcdpr sim --robot R` and the launch argument `robot:=R` override `robot`.
# Doubles are written with a decimal point (ROS parameters are typed).
/**:
  ros__parameters:
    robot: lab_4prpr

/**/sim_hardware:
  ros__parameters:
    rate_hz: 1000.0               # physics step rate (Hz), fixed step 1 ms
    publish_rate_hz: 100.0        # joint_states / platform_pose rate (Hz)
    command_timeout_s: 0.5        # watchdog: safe hold after this long without a good command (s); ceiling 5 s
    hold_tension: -1.0            # safe-hold tension (N); negative: T_min + 10 % of the range
    winch_time_constant_s: 0.02   # winch tension loop lag (s)
    winch_rate_limit: 0.0         # winch tension slew limit (N/s); 0: 10 T_max per second
    # initial_pose (read-only): planar [x m, y m, phi rad], default [0.0, 0.0, 0.0]; spatial
    # [x, y, z m, rx, ry, rz rad], default the frame-box centre (not set here: one file serves both)
    frame_id: world
    diagnostics_period_s: 1.0
    # autostart (default true): managed node, configures and activates itself (msg_docs/lifecycle.md);
    # the launch file sets it false and brings the rig up first
    # slider_status defaults to the robot file; e.g. [locked, locked, locked, active]
    # actuator_names is read back (the command order); set it here only to assert an order.

# The control nodes (model_node, tension_allocator, pose_controller) read config/control.yaml first;
# a section `/**/<node>:` with `ros__parameters:` added here overrides it for that node.
