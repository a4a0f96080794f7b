# A rig fault that started or ended at the start of a control tick
# (scheduled in rig.faults, or injected over ~/inject_fault). Recorded in
# bags, so that replay reproduces a run with its faults.

uint8 ORIGIN_SCHEDULE=0
uint8 ORIGIN_SERVICE=1

builtin_interfaces/Time stamp  # simulation time of the tick's start
uint64 step                    # the solver step the tick starts at
string channel                 # encoder, strain_gauge or actuator
string kind                    # the fault (docs/hil.md, Faults)
float64 value                  # the kind's value (0 for the kinds that take none)
float64 duration               # s of simulated time; 0: until cleared
bool active                    # true: it started; false: it ended
bool cleared                   # it ended by ~/clear_faults, not by its duration
uint8 origin                   # ORIGIN_*
