# A team hold ordered by the supervisor (ground_station), published on /formation/team_hold
# (reliable, transient-local, depth 1, so a controller that starts later learns it too).
# Every rpt_controller stops the trajectories of switches up to `switch_id` and hovers; a
# trajectory of a later switch (planned after the hold, from where the drones stopped) is flown.

# mode: how a drone that is flying a trajectory comes to a stop
uint8 MODE_PLAN = 0         # along its verified trajectory: every controller ramps its
                            # virtual-time rate from 1 to 0 over stop_time from header.stamp
                            # (the team stays on its continuous-time-verified geometry)
uint8 MODE_BRAKE = 1        # along the tangent of its reference at header.stamp, with the
                            # same deceleration profile (brake in place)

std_msgs/Header header                  # stamp: the hold instant every stop is timed from
uint32 hold_id                          # increases by one for every hold of this supervisor
uint32 switch_id                        # every trajectory of a switch <= switch_id is stopped
                                        # or, not started yet, cancelled
uint8 mode                              # MODE_*
float64 stop_time                       # s, length of the ramp to a stop (> 0)
string reason                           # why: the operator, or the fault that was detected
string[] drones                         # the drones the fault concerns (empty: operator)
