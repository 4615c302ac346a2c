# A team of real vehicles, flown with `formation fly --config config/real_team.yaml` (copy this
# file and edit it). Format: formation_core.team. With `real: true` no flight_sim is started:
# the bridge links to the autopilots below, forwards each drone's UWB pose to it as
# VISION_POSITION_ESTIMATE (position_source: uwb, the default of a real team) and sets the
# EKF origin. Set the autopilot parameters of src/mavlink_bridge/README.md on every vehicle.
real: true
# the EKF origin the bridge sets on every vehicle (SET_GPS_GLOBAL_ORIGIN): any fixed point
# near the room, deg, deg, m AMSL; ArduPilot needs it to arm without GPS
origin: {lat: 48.137, lon: 11.575, alt: 520.0}
drones:
  # mavlink_url: the telemetry radio or companion link of each vehicle; sysid: its SYSID_THISMAV
  # (ArduPilot) / MAV_SYS_ID (PX4); uwb_topic: where the UWB system publishes its pose
  # (geometry_msgs/PoseStamped, world ENU; default /<name>/uwb/pose); home is optional
  - {name: drone_0, mavlink_url: 'udpin:0.0.0.0:14550', sysid: 1, uwb_topic: /drone_0/uwb/pose}
  - {name: drone_1, mavlink_url: 'udpin:0.0.0.0:14551', sysid: 2, uwb_topic: /drone_1/uwb/pose}
  - {name: drone_2, mavlink_url: 'udpin:0.0.0.0:14552', sysid: 3, uwb_topic: /drone_2/uwb/pose}
  # a vehicle with a position of its own (GPS, a companion computer): the bridge forwards
  # nothing to it; its controller still flies by its UWB pose
  # - {name: drone_3, mavlink_url: '/dev/ttyUSB0', sysid: 4, position_source: vehicle}
vehicle: {radius: 0.75, half_height: 1.0, safety_margin: 0.15}
limits: {v_h: 1.0, a_h: 1.0, v_v: 0.5, a_v: 0.5}
room: {x: [0.0, 7.0], y: [0.0, 16.0], z: [0.0, 6.0]}
parameters:
  rpt_controller:
    pose_timeout: 0.5
