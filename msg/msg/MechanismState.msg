# Full state of the simulated flexible slider-crank after a control tick.
# SI units; angles not wrapped. header.stamp is simulation time.

uint8 SOURCE_LAW=0
uint8 SOURCE_COMMAND=1
uint8 SOURCE_LAW_PLUS_COMMAND=2

uint8 STATUS_RUNNING=0
uint8 STATUS_PAUSED=1
uint8 STATUS_TRIPPED=2

std_msgs/Header header
uint64 step                    # solver steps since start or the last reset
float64 crank_angle            # rad, phi
float64 crank_speed            # rad/s
float64 crank_acceleration     # rad/s^2
float64 rod_angle              # rad, psi, from +x
float64 rod_angular_velocity   # rad/s
float64 slider_position        # m, x_B
float64 slider_velocity        # m/s
float64 torque                 # N m, applied over the last step
float64 torque_command         # N m, the command part of it
uint8 torque_source            # SOURCE_*
string[] dof_names             # elastic DOFs, the paper's eq. 12 order (u2, w2, theta2_crank, ...)
float64[] dof_values           # m or rad
float64[] dof_rates            # m/s or rad/s
NodeDeflection[] nodes         # crank nodes, then rod nodes
float64 mid_defl               # m, rod midspan deflection relative to the chord A-B, along n
uint8 solver_status            # STATUS_*
string status_message          # why, when tripped
float64 yield_margin           # 1 - outer-fibre strain / yield strain of the link nearest its yield:
                               #   1 at rest, 0 at yield (the node trips there)
