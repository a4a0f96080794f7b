# The rod's midspan strain gauge as the rig reads it: a quarter bridge, an
# amplifier and an ADC (docs/hil.md). header.stamp is simulation time.

std_msgs/Header header
int32 raw                      # ADC count
float64 voltage                # V at the ADC input: raw x LSB
float64 strain                 # calibrated strain, dimensionless (1e-6 = 1 microstrain):
                               #   4 voltage / (gain x excitation x gauge factor)
