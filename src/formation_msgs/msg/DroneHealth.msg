# One drone's health as the supervisor judges it (part of formation_msgs/TeamHealth).
# Ages are seconds since the last message of that stream (inf: never heard).

string drone                            # drone name
bool healthy                            # every stream below is alive and the link is up
bool controller_ok                      # /<drone>/tracking within controller_timeout
bool pose_ok                            # /<drone>/uwb/pose within pose_timeout, and fresh for
                                        # the controller (its stale_pose flag is clear)
bool link_ok                            # the bridge reports the link up and its telemetry
                                        # (/<drone>/mavlink/odom) is within link_timeout
bool flying                             # the autopilot reports the vehicle in the air (or
                                        # taking off or landing)
float64 controller_age                  # s
float64 pose_age                        # s
float64 link_age                        # s, since the last bridge telemetry
float64 state_age                       # s, since the last VehicleState
string problem                          # empty when healthy, else what is wrong (one line)
