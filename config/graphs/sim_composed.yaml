# The closed loop of graphs/sim.yaml with its three nodes composed in ONE process
# (`ros2 run exo_sim composed_loop`, docs/LOOP_TIMING.md): the same nodes, names,
# parameter files, topics and services, one executor. `node_names` lists the nodes the
# process hosts: the bringup waits for each of them, and for the union of their topics
# and services below. Paths are relative to config/.
name: sim_composed
nodes:
  - name: composed_loop
    package: exo_sim
    executable: composed_loop
    node_names: [sim_joint_driver, trajectory_supervisor, impedance_controller]
    params: [params/sim_joint_driver.yaml, params/trajectory_supervisor.yaml,
             params/impedance_controller.yaml]
    inputs: [robot_file, control_mode]
    gated: true
    publishes: [/exo/joint_states, /exo/joint_reference, /exo/supervisor_state,
                /exo/joint_torque_command]
    # joint states: /exo/joint_states (lockstep) or /exo/joint_states/control (realtime)
    subscribes: [/exo/joint_reference, /exo/joint_torque_command]
    services: [/exo/set_mode, /exo/driver/reset, /exo/driver/clear_fault,
               /exo/driver/gate]
