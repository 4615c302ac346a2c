# The team's health, published by the supervisor on /formation/health (reliable,
# transient-local, depth 1) at its publish rate and on every change. pattern_server refuses a
# switch while any drone is unhealthy, or while this report is missing or older than its
# health_timeout (no supervisor alive).

std_msgs/Header header                  # stamp: when judged
bool healthy                            # every drone healthy
DroneHealth[] drones                    # one per drone of the team, in team order
uint32 hold_id                          # the supervisor's last TeamHold (0: none)
string message                          # empty when healthy, else the problems in one line
