# Joint torque command of the impedance controller on /exo/joint_torque_command.
# Eq. 23 of the single-leg paper: effort = Kp(q_ref - q) + Kd(qd_ref - qd) + G(q),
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
uint8 STATUS_OK = 0
uint8 STATUS_NO_REFERENCE = 1     # reference missing or stale: PD part is zero
uint8 STATUS_STATE_STALE = 2      # joint state stale: gravity of the last valid posture
uint8 STATUS_RAMPING = 3          # PD part ramping in after a reference gap
uint8 status
