# One vehicle's MAVLink link and autopilot state, published by mavlink_bridge on
# /<drone>/mavlink/state (reliable, depth 1) at 1 Hz and on every change.

uint8 AUTOPILOT_UNKNOWN = 0
uint8 AUTOPILOT_ARDUPILOT = 3           # MAV_AUTOPILOT_ARDUPILOTMEGA
uint8 AUTOPILOT_PX4 = 12                # MAV_AUTOPILOT_PX4

# landed_state: MAV_LANDED_STATE values from EXTENDED_SYS_STATE
uint8 LANDED_STATE_UNDEFINED = 0
uint8 LANDED_STATE_ON_GROUND = 1
uint8 LANDED_STATE_IN_AIR = 2
uint8 LANDED_STATE_TAKEOFF = 3
uint8 LANDED_STATE_LANDING = 4

std_msgs/Header header                  # stamp: when this state was read
string drone                            # drone name
bool connected                          # a heartbeat arrived within the link-loss timeout
float64 last_heartbeat_age              # s since the last vehicle heartbeat (inf: never)
uint8 sysid                             # vehicle MAVLink system id
uint8 autopilot                         # AUTOPILOT_*, from HEARTBEAT.autopilot
string mode                             # flight mode name decoded for that autopilot
bool armed                              # from HEARTBEAT.base_mode
bool setpoint_mode                      # the mode accepts external setpoints (GUIDED/OFFBOARD)
uint8 landed_state                      # LANDED_STATE_*
bool accepting_setpoints                # connected, armed, setpoint mode and in the air: the
                                        # bridge forwards acceleration setpoints now
bool holding                            # setpoints went silent: the bridge sent a safe hold
uint32 setpoints_sent                   # SET_POSITION_TARGET_LOCAL_NED messages sent so far
string message                          # last notable event (link lost, duplicate sysid, ...)

# readiness and power (indoor flight: the autopilot's own prearm state; see mavlink_bridge README)
bool ready                              # the autopilot would arm now: SYS_STATUS prearm bit where
                                        # it is reported, else the bridge's EKF/GPS rule
string not_ready_reason                 # why not: the last "PreArm: ..." text or the rule that
                                        # failed; empty when ready
float32 battery_voltage                 # V, from SYS_STATUS / BATTERY_STATUS; NaN when unknown
int8 battery_remaining                  # percent 0..100; -1 when unknown
