# The simulated show of `make demo`: six drones in the 7 m x 16 m x 6 m room.
# Format: formation_core.team (every node reads it through scripts/<node>).
drones:
  - {name: drone_0, mavlink_url: 'udpout:127.0.0.1:14600', sysid: 1, home: [1.25, 5.5, 0.0]}
  - {name: drone_1, mavlink_url: 'udpout:127.0.0.1:14601', sysid: 2, home: [3.5, 5.5, 0.0]}
  - {name: drone_2, mavlink_url: 'udpout:127.0.0.1:14602', sysid: 3, home: [5.75, 5.5, 0.0]}
  - {name: drone_3, mavlink_url: 'udpout:127.0.0.1:14603', sysid: 4, home: [1.25, 10.5, 0.0]}
  - {name: drone_4, mavlink_url: 'udpout:127.0.0.1:14604', sysid: 5, home: [3.5, 10.5, 0.0]}
  - {name: drone_5, mavlink_url: 'udpout:127.0.0.1:14605', sysid: 6, home: [5.75, 10.5, 0.0]}
# homes 2.25 m apart and 1.25 m from the side walls: a drone that hovers on noisy UWB wanders
# about 0.15 m, and a switch must start at least the planning radius (0.9 m) from a wall
# radius 0.75 m: the 1.5 m horizontal safety distance the flight is checked against; planners
# add the 0.15 m safety margin (1.8 m planned), the paper's threshold for tracking error
vehicle: {radius: 0.75, half_height: 1.0, safety_margin: 0.15}
limits: {v_h: 1.0, a_h: 1.0, v_v: 0.5, a_v: 0.5}
room: {x: [0.0, 7.0], y: [0.0, 16.0], z: [0.0, 6.0]}
parameters:
  rpt_controller:
    # the simulated UWB drops out for 0.2 s now and then: the Kalman filter bridges up to
    # 0.5 s before the controller declares the pose stale and brakes (default 0.2 s)
    pose_timeout: 0.5
