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
bool accepting_setpoints                # connected, armed, setpoint mode, in the air and the
                                        # autopilot's own takeoff over (taking_off false): the
                                        # bridge forwards acceleration setpoints now
bool holding                            # setpoints went silent: the bridge sent a safe hold
uint32 setpoints_sent                   # SET_POSITION_TARGET_LOCAL_NED messages sent so far
string message                          # last notable event (link lost, duplicate sysid, ...)

# readiness and power (indoor flight: the autopilot's own prearm state; see mavlink_bridge README)
bool ready                              # the bridge would arm it now: the autopilot's SYS_STATUS
                                        # prearm bit where it is reported (else the bridge's
                                        # EKF/GPS rule), the EKF origin echoed where the bridge
                                        # sets it, the failsafe parameters read back as set
string not_ready_reason                 # why not: the last "PreArm: ..." text or the rule that
                                        # failed; empty when ready
float32 battery_voltage                 # V, from SYS_STATUS / BATTERY_STATUS; NaN when unknown
int8 battery_remaining                  # percent 0..100; -1 when unknown

# takeoff, external position, failsafes and restarts (added with the indoor-autopilot work)
bool taking_off                         # the autopilot's own takeoff is climbing or settling:
                                        # setpoints are not forwarded yet
string position_source                  # "vehicle" (its own: GPS, companion) or "uwb" /
                                        # "odometry" (the bridge forwards the ground station's)
bool origin_set                         # the vehicle echoed the team's EKF origin (always false
                                        # when the bridge sets none)
uint32 poses_forwarded                  # VISION_POSITION_ESTIMATE / ODOMETRY sent so far
float64 last_pose_age                   # s since the last forwarded position (inf: none)
bool failsafes_set                      # every failsafe parameter reads back as the bridge set
string failsafes                        # the failsafe parameters read back, e.g.
                                        # "GUID_TIMEOUT=0.5 (was 3), FS_GCS_ENABLE=5 (was 0)"
float64 bridge_start                    # ROS time (s) this bridge process started: a new value
                                        # means a restarted bridge (nothing of the old stream is
                                        # sent; the vehicle holds where it is until setpoints)
uint32 link_ups                         # connections to this vehicle since bridge_start
