# One footplate sample: four force-sensing resistors and an IMU under one foot.
std_msgs/Header header
string side                  # "left" or "right"
uint8 FSR_HEEL = 0
uint8 FSR_LATERAL_MIDFOOT = 1
uint8 FSR_FIRST_METATARSAL = 2
uint8 FSR_HALLUX = 3
float64[4] force             # N, indexed by the FSR_* constants
sensor_msgs/Imu imu
