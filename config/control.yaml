# Parameters of the control nodes of the closed loop: model_node, tension_allocator, pose_controller.
# Loaded before config/sim.yaml by `rcdpr demo`, `rcdpr sim` and `ros2 launch rcdpr_ros sim.launch.py`.
#
# `/**:` applies to every node (values a node does not declare are ignored); `/**/<node>:` to one node
# in any namespace. The values below are the nodes' built-in defaults, tuned on lab_4prpr
# (2 kg platform, 0.5-100 N cables, +-40 N sliders). Doubles are written with a decimal point.
# `ros2 param describe /<node> <name>` shows each parameter's description and range.
/**:
  ros__parameters:
    # robot comes from config/sim.yaml (or `robot:=`); it is not repeated here so a custom file wins.
    formulation: statics            # statics | paper (paper: model_node only; the commanding nodes refuse it)
    # slider_status defaults to the robot file; change it at run time on one node of the rig (the rig
    # first), e.g. `ros2 param set /sim_hardware slider_status "[locked, active, locked, active]"`: the
    # others adopt it from the latched slider_status topic (msg_docs/slider_status.md)
    # required_wrench_box (default []: the zero wrench) | [fx, fy, mz] | [fx_min, fy_min, mz_min, fx_max, fy_max, mz_max]

/**/model_node:
  ros__parameters:
    aws_rate_hz: 10.0               # available wrench set: aws_summary, aws_polytope, diagnostics (Hz)
    max_rate_hz: 500.0              # flood guard: largest rate of processed joint_states (Hz); 0: all
    jacobian_max_rate_hz: 200.0     # wrench_jacobian with each sample, at most this often (Hz)
    stamp_tolerance_s: 1.0          # report joint_states stamps further than this from the clock (s)
    fk_tolerance: 1.0e-9            # forward kinematics step tolerance (m, rad)
    frame_id: world                 # frame of the pose and twist estimates
    aws_frame: platform             # frame of wrench_jacobian rows and of the AWS: platform | world
    marker_frame: world             # aws_polytope frame_id; drawn around the platform position in `world`
    marker_scale: [0.005, 0.005, 0.1]  # m per N (fx, fy), m per N m (mz)
    state_timeout_s: 0.5
    diagnostics_period_s: 1.0
    plausible_cable_speed: 10.0     # fastest winch (m/s): faster length jumps reject the sample
    plausible_slider_speed: 5.0     # fastest carriage (m/s)
    velocity_tolerance: 0.3         # reported vs differentiated velocity (m/s, + 50 %): else differentiated

/**/tension_allocator:
  ros__parameters:
    solver: daqp                    # daqp | quadprog | osqp | nullspace | closed_form | qpsolvers:<name>
    tension_reference: 15.0         # preferred tension (N); negative: middle of the range
    tension_weight: 1.0
    slider_force_weight: 1.0
    rate_weight: 0.0                # weight of |x - x_prev|^2
    max_step: 0.0                   # largest force change per command (N); 0: no rate limit
    slider_kp: 25.0                 # slider hold: a = clip(kp (s_t - s) - kd v, +-a_max)  (1/s^2)
    slider_kd: 9.0                  # (1/s)
    slider_max_accel: 4.0           # a_max (m/s^2)
    slider_max_speed: 0.2           # hold reference speed towards a new target (m/s)
    state_timeout_s: 0.2            # no usable joint_states for this long: stop commanding
    hold_tension: -1.0              # safe hold tension (N); negative: T_min + 10 %
    stamp_tolerance_s: 1.0          # joint_states stamps further than this from the clock (s) are stale
    stale_stamps: reject            # reject (stale samples not used) | report (used, with a warning)
    command_layout: actuator_names  # actuator_names (cables + active sliders) | all_sliders
    fk_tolerance: 1.0e-9
    diagnostics_period_s: 0.5       # 2 Hz aggregated status, solve-time percentiles
    # autostart (default true): managed node, configures and activates itself (msg_docs/lifecycle.md);
    # the launch file sets it false and brings the rig up first
    # while active, changes that weaken safety (longer state_timeout_s, higher slider limits, ...) are refused
    plausible_cable_speed: 10.0     # joint_states plausibility, as on model_node
    plausible_slider_speed: 5.0
    velocity_tolerance: 0.3
    slider_min_separation: 0.05     # least distance between carriages of one rail in slider_targets (m)
    # command_sources (default []: any one node): nodes allowed to write wrench_command, e.g. [pose_controller]

/**/pose_controller:
  ros__parameters:
    rate_hz: 100.0                  # wrench_command rate (Hz): the cap with trigger estimate
    trigger: estimate               # estimate: a command per pose estimate (least delay) | timer
    kp: [50.0, 50.0, 1.5]           # N/m, N/m, N m/rad
    kd: [18.0, 18.0, 0.45]          # N s/m, N s/m, N m s/rad
    ki: [0.0, 0.0, 0.0]             # integral gains; 0 disables
    integral_limit: [5.0, 5.0, 0.2] # N, N, N m
    max_speed: [0.25, 0.25, 0.5]    # peak reference speed (m/s, m/s, rad/s)
    min_duration: 0.5               # shortest move (s)
    slider_speed: 0.15              # peak slider reference speed (m/s)
    aws_usage: 0.8                  # fraction of the available wrench set the command may use
    margin_threshold: 2.0           # re-plan the sliders when the margin at the goal is below this
    margin_target: 4.0              # margin the planner aims for (least slider travel)
    planner_budget: 1000            # margin evaluations per plan
    min_gap: 0.1                    # least gap between sliders on one rail (m)
    estimate_timeout_s: 0.2
    diagnostics_period_s: 0.5
    sample_period_s: 0.01           # joint_states period of the driver (s): the control period with trigger estimate
    loop_delay_s: 0.01              # sample to command acting on the rig (s)  } the kp, kd stability bound
    actuator_lag_s: 0.02            # winch tension loop time constant (s)     } (refused beyond it)
    gain_margin: 2.0                # kp, kd must stay stable when doubled
    goal_rate_hz: 10.0              # goals planned at most this often; the newest waits
