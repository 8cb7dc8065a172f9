# State of the trajectory supervisor on /exo/supervisor_state (latched, and on each change).
std_msgs/Header header
uint8 MODE_IDLE = 0
uint8 MODE_HOLD = 1
uint8 MODE_STEP_TEST = 2
uint8 MODE_WALK = 3
uint8 MODE_FAULT = 4
uint8 mode
string mode_name
string scenario              # scenario running, or last run (held in HOLD); empty if none
int32 segment_index          # STEP_TEST: current segment of the cycle; -1: none
float64 time_in_segment      # s
uint32 cycle                 # completed scenario repetitions or gait cycles
bool blending                # true while blending after a mode change or stopping smoothly
string fault_reason          # empty unless mode is MODE_FAULT
