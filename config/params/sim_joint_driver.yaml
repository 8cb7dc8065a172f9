# Parameters of `ros2 run exo_sim sim_joint_driver` (see src/exo_sim/README.md).
# robot_file and control_mode come from the bringup's command line.
sim_joint_driver:
  ros__parameters:
    control_period_s: 0.001        # 1 kHz, the paper's real-time target (docs/PAPERS.md)
    substeps: 10                   # 0.1 ms RK4 integration steps
    command_timeout_s: 0.05        # a setpoint older than this: zero torque (a fault once armed)
    setpoint_hold_s: 0.02          # realtime: then the stiffness ramps out until command_timeout_s
    initial_position_deg: [0.0, 0.0, 0.0]
    lockstep_command_wait_s: 10.0  # lockstep: wall time before COMMAND_MISSING latches (a dead controller)
    deadline_s: 0.01               # realtime: a setpoint older than 10 ms at use is late
    arm_timeout_s: 5.0             # realtime: not armed 5 s after the first command is a fault
    max_consecutive_misses: 20     # realtime: safety fault after this many late setpoints in a row
    max_miss_ratio: 0.01           # realtime: WARN above this share of misses (1000 periods)
    arm_after_periods: 1000        # realtime: ages watched once 1 s of periods in a row were fresh
    diagnostics_period_s: 1.0
    # realtime only, where permitted (else one WARN): the loop thread on CPU 1 at SCHED_FIFO
    # 90 and the executor thread at 70, so that neither the loop nor the thread holding the
    # GIL it waits for is preempted by an ordinary process; middleware threads stay normal
    # (docs/LOOP_TIMING.md)
    cpu_affinity: ""
    loop_cpu_affinity: "1"
    rt_priority: 70
    loop_rt_priority: 90
