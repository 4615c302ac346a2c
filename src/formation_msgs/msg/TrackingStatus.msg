# How one drone's controller is tracking, published by rpt_controller on /<drone>/tracking at
# the control rate. Frame: world (ENU).

uint8 STATE_HOLD = 0          # no trajectory: holding the position where it started
uint8 STATE_TRACKING = 1      # following a trajectory
uint8 STATE_FINISHED = 2      # trajectory ended: holding its end point
uint8 STATE_STALE = 3         # pose stale or invalid: hover-and-brake, integrator frozen

std_msgs/Header header                  # stamp: control step time
string drone                            # drone name
uint8 state                             # STATE_*
uint32 switch_id                        # switch_id of the trajectory being tracked (0: none)
geometry_msgs/Vector3 position_error    # m, reference minus estimated position
float64 position_error_norm             # m, norm of position_error
float64 virtual_time                    # s, s(t): where on the trajectory the reference is
float64 s_dot                           # 1, virtual-time rate exp(-k_s |p_e|), 1 = real time
bool saturated                          # the acceleration or tilt limit clipped the command
bool stale_pose                         # the last pose is older than the limit or NaN

# the fault-safety rules (rpt_controller README: stale plans, team holds)
bool acting                             # the last VehicleState (fresh) says the vehicle acts
                                        # on setpoints; false also while none was ever heard
uint32 hold_id                          # the newest TeamHold this controller obeys (0: none)
uint32 refused_switch_id                # the last trajectory this controller refused to fly
                                        # (stale: started before it could join and its drone is
                                        # not at that plan's position); 0: none

# the supervisor's setpoint-rate rule (ground_station README: min_setpoint_rate)
uint32 setpoints                        # acceleration setpoints this controller has published
                                        # for this drone since it started (the rate is its
                                        # growth over the header stamps)
