# Joint torque command of the impedance controller on /exo/joint_torque_command.
# Eq. 23 of Sarajchi & Sirlantzis: effort = Kp(q_ref - q) + Kd(qd_ref - qd) + G(q),
# after saturation. Arrays are parallel to `name`; efforts in N*m.
std_msgs/Header header
# Stamp of the sensor_msgs/JointState this command was computed from: the driver uses it
# for lockstep and for the state-to-command latency.
builtin_interfaces/Time state_stamp
string[] name
float64[] effort          # total commanded torque, after saturation
float64[] effort_pd       # Kp(q_ref - q) + Kd(qd_ref - qd), after any ramp
float64[] effort_gravity  # G(q) part (exoskeleton plus the compensated share of the child)
bool[] saturated          # true where the total was clipped to the torque limit
# Why the command looks like this (exo_control.impedance.ControlStatus).
uint8 STATUS_ACTIVE = 0             # full PD + gravity compensation
uint8 STATUS_RAMPING = 1            # PD part ramping in (start-up, after a gap, gain change)
uint8 STATUS_REFERENCE_MISSING = 2  # no reference yet: gravity compensation only
uint8 STATUS_REFERENCE_STALE = 3    # reference older than its timeout: gravity only
uint8 STATUS_STATE_STALE = 4        # joint state stale: gravity of the last valid posture
uint8 STATUS_NO_STATE = 5           # no valid joint state yet: zero torque
uint8 STATUS_SAFE_OUTPUT = 6        # an input was refused: gravity of the last valid posture
uint8 status
# Joint-level impedance command (exo_core.control.joint_impedance). A joint driver
# evaluates, on its own newest measured state, every control period,
#   u = stiffness * (position - q) + damping * (velocity - qd) + effort_feedforward,
# clipped to +-min(its own torque limit, effort_limit). On the state this command was
# computed from (state_stamp) u equals `effort`. The six arrays are parallel to `name`,
# or all empty: then `effort` is a pure torque command (zero stiffness and damping).
float64[] position            # setpoint q_d, rad
float64[] velocity            # setpoint qd_d, rad/s
float64[] stiffness           # Kp, N*m/rad, >= 0 (the PD ramp included)
float64[] damping             # Kd, N*m*s/rad, >= 0 (the PD ramp included)
float64[] effort_feedforward  # tau_ff, N*m: the gravity part
float64[] effort_limit        # the controller's torque limit, N*m, > 0
