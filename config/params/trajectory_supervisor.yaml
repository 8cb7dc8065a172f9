# Parameters of `ros2 run exo_control trajectory_supervisor` (src/exo_control/README.md).
# robot_file comes from the bringup's command line; scenarios_dir defaults to config/scenarios.
trajectory_supervisor:
  ros__parameters:
    blend_max_velocity_deg_s: [30.0, 30.0, 30.0]  # mode-change blends
    max_step_deg: [35.0, 45.0, 20.0]              # largest step a step scenario may make
    stop_s: 1.0                                   # smooth stop of a walk or a blend
    state_period_s: 0.1                           # /exo/supervisor_state period (graph time)
    fault_on_driver_error: true
    rt_priority: 0                                # realtime: SCHED_FIFO where permitted (0: normal)
