# State of the trajectory supervisor on /exo/supervisor_state (latched, and on each change).
std_msgs/Header header
uint8 MODE_IDLE = 0
uint8 MODE_HOLD = 1
uint8 MODE_STEP_TEST = 2
uint8 MODE_WALK = 3
uint8 MODE_FAULT = 4
uint8 mode
string mode_name
string scenario              # scenario name in STEP_TEST / WALK, empty otherwise
uint32 segment_index         # STEP_TEST: current segment
float64 time_in_segment      # s
uint32 cycle                 # completed scenario repetitions or gait cycles
bool blending                # true while blending from the measured posture after a mode change
string fault_reason          # empty unless mode is MODE_FAULT
