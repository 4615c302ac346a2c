# The 50-drone simulated show (issue 15): `make demo ARGS='--config config/show50.yaml'`.
# A 30 m x 30 m x 10 m room (the paper's 50-drone studies use a 30 m cube), homes on a 10 x 5
# grid 2.5 m apart, and one team_controller process for the 50 drones (controller: team):
# 50 rpt_controller processes would need about five cores (src/rpt_controller/README.md).
# Format: formation_core.team; `show.sequence` is what `formation show` flies by default.
drones:
  - {name: drone_0, mavlink_url: 'udpout:127.0.0.1:14600', sysid: 1, home: [3.75, 10.00, 0.0]}
  - {name: drone_1, mavlink_url: 'udpout:127.0.0.1:14601', sysid: 2, home: [6.25, 10.00, 0.0]}
  - {name: drone_2, mavlink_url: 'udpout:127.0.0.1:14602', sysid: 3, home: [8.75, 10.00, 0.0]}
  - {name: drone_3, mavlink_url: 'udpout:127.0.0.1:14603', sysid: 4, home: [11.25, 10.00, 0.0]}
  - {name: drone_4, mavlink_url: 'udpout:127.0.0.1:14604', sysid: 5, home: [13.75, 10.00, 0.0]}
  - {name: drone_5, mavlink_url: 'udpout:127.0.0.1:14605', sysid: 6, home: [16.25, 10.00, 0.0]}
  - {name: drone_6, mavlink_url: 'udpout:127.0.0.1:14606', sysid: 7, home: [18.75, 10.00, 0.0]}
  - {name: drone_7, mavlink_url: 'udpout:127.0.0.1:14607', sysid: 8, home: [21.25, 10.00, 0.0]}
  - {name: drone_8, mavlink_url: 'udpout:127.0.0.1:14608', sysid: 9, home: [23.75, 10.00, 0.0]}
  - {name: drone_9, mavlink_url: 'udpout:127.0.0.1:14609', sysid: 10, home: [26.25, 10.00, 0.0]}
  - {name: drone_10, mavlink_url: 'udpout:127.0.0.1:14610', sysid: 11, home: [3.75, 12.50, 0.0]}
  - {name: drone_11, mavlink_url: 'udpout:127.0.0.1:14611', sysid: 12, home: [6.25, 12.50, 0.0]}
  - {name: drone_12, mavlink_url: 'udpout:127.0.0.1:14612', sysid: 13, home: [8.75, 12.50, 0.0]}
  - {name: drone_13, mavlink_url: 'udpout:127.0.0.1:14613', sysid: 14, home: [11.25, 12.50, 0.0]}
  - {name: drone_14, mavlink_url: 'udpout:127.0.0.1:14614', sysid: 15, home: [13.75, 12.50, 0.0]}
  - {name: drone_15, mavlink_url: 'udpout:127.0.0.1:14615', sysid: 16, home: [16.25, 12.50, 0.0]}
  - {name: drone_16, mavlink_url: 'udpout:127.0.0.1:14616', sysid: 17, home: [18.75, 12.50, 0.0]}
  - {name: drone_17, mavlink_url: 'udpout:127.0.0.1:14617', sysid: 18, home: [21.25, 12.50, 0.0]}
  - {name: drone_18, mavlink_url: 'udpout:127.0.0.1:14618', sysid: 19, home: [23.75, 12.50, 0.0]}
  - {name: drone_19, mavlink_url: 'udpout:127.0.0.1:14619', sysid: 20, home: [26.25, 12.50, 0.0]}
  - {name: drone_20, mavlink_url: 'udpout:127.0.0.1:14620', sysid: 21, home: [3.75, 15.00, 0.0]}
  - {name: drone_21, mavlink_url: 'udpout:127.0.0.1:14621', sysid: 22, home: [6.25, 15.00, 0.0]}
  - {name: drone_22, mavlink_url: 'udpout:127.0.0.1:14622', sysid: 23, home: [8.75, 15.00, 0.0]}
  - {name: drone_23, mavlink_url: 'udpout:127.0.0.1:14623', sysid: 24, home: [11.25, 15.00, 0.0]}
  - {name: drone_24, mavlink_url: 'udpout:127.0.0.1:14624', sysid: 25, home: [13.75, 15.00, 0.0]}
  - {name: drone_25, mavlink_url: 'udpout:127.0.0.1:14625', sysid: 26, home: [16.25, 15.00, 0.0]}
  - {name: drone_26, mavlink_url: 'udpout:127.0.0.1:14626', sysid: 27, home: [18.75, 15.00, 0.0]}
  - {name: drone_27, mavlink_url: 'udpout:127.0.0.1:14627', sysid: 28, home: [21.25, 15.00, 0.0]}
  - {name: drone_28, mavlink_url: 'udpout:127.0.0.1:14628', sysid: 29, home: [23.75, 15.00, 0.0]}
  - {name: drone_29, mavlink_url: 'udpout:127.0.0.1:14629', sysid: 30, home: [26.25, 15.00, 0.0]}
  - {name: drone_30, mavlink_url: 'udpout:127.0.0.1:14630', sysid: 31, home: [3.75, 17.50, 0.0]}
  - {name: drone_31, mavlink_url: 'udpout:127.0.0.1:14631', sysid: 32, home: [6.25, 17.50, 0.0]}
  - {name: drone_32, mavlink_url: 'udpout:127.0.0.1:14632', sysid: 33, home: [8.75, 17.50, 0.0]}
  - {name: drone_33, mavlink_url: 'udpout:127.0.0.1:14633', sysid: 34, home: [11.25, 17.50, 0.0]}
  - {name: drone_34, mavlink_url: 'udpout:127.0.0.1:14634', sysid: 35, home: [13.75, 17.50, 0.0]}
  - {name: drone_35, mavlink_url: 'udpout:127.0.0.1:14635', sysid: 36, home: [16.25, 17.50, 0.0]}
  - {name: drone_36, mavlink_url: 'udpout:127.0.0.1:14636', sysid: 37, home: [18.75, 17.50, 0.0]}
  - {name: drone_37, mavlink_url: 'udpout:127.0.0.1:14637', sysid: 38, home: [21.25, 17.50, 0.0]}
  - {name: drone_38, mavlink_url: 'udpout:127.0.0.1:14638', sysid: 39, home: [23.75, 17.50, 0.0]}
  - {name: drone_39, mavlink_url: 'udpout:127.0.0.1:14639', sysid: 40, home: [26.25, 17.50, 0.0]}
  - {name: drone_40, mavlink_url: 'udpout:127.0.0.1:14640', sysid: 41, home: [3.75, 20.00, 0.0]}
  - {name: drone_41, mavlink_url: 'udpout:127.0.0.1:14641', sysid: 42, home: [6.25, 20.00, 0.0]}
  - {name: drone_42, mavlink_url: 'udpout:127.0.0.1:14642', sysid: 43, home: [8.75, 20.00, 0.0]}
  - {name: drone_43, mavlink_url: 'udpout:127.0.0.1:14643', sysid: 44, home: [11.25, 20.00, 0.0]}
  - {name: drone_44, mavlink_url: 'udpout:127.0.0.1:14644', sysid: 45, home: [13.75, 20.00, 0.0]}
  - {name: drone_45, mavlink_url: 'udpout:127.0.0.1:14645', sysid: 46, home: [16.25, 20.00, 0.0]}
  - {name: drone_46, mavlink_url: 'udpout:127.0.0.1:14646', sysid: 47, home: [18.75, 20.00, 0.0]}
  - {name: drone_47, mavlink_url: 'udpout:127.0.0.1:14647', sysid: 48, home: [21.25, 20.00, 0.0]}
  - {name: drone_48, mavlink_url: 'udpout:127.0.0.1:14648', sysid: 49, home: [23.75, 20.00, 0.0]}
  - {name: drone_49, mavlink_url: 'udpout:127.0.0.1:14649', sysid: 50, home: [26.25, 20.00, 0.0]}
vehicle: {radius: 0.75, half_height: 1.0, safety_margin: 0.15}
limits: {v_h: 1.0, a_h: 1.0, v_v: 0.5, a_v: 0.5}
room: {x: [0.0, 30.0], y: [0.0, 30.0], z: [0.0, 10.0]}
controller: team
parameters:
  flight_sim:
    # 50 tags share one UWB system: each gets 25 fixes a second (a real TDMA system's share
    # for 50 tags is of that order, not the 50 Hz of a single tag); the ground truth, only
    # recorded for the report, likewise. Physics (with the MAVLink input and telemetry) at
    # 50 Hz, the controllers' rate. At the six-drone rates (50 / 50 / 100 Hz) the show's
    # processes need more than this machine's 2 cores, and so far at these too
    # (src/ground_station/README.md, "The 50-drone show")
    uwb_rate: 25.0
    ground_truth_rate: 25.0
    physics_rate: 50.0
  supervisor:
    # the watchdog judges 50 drones 20 times a second rather than at the control rate (50 Hz):
    # a hold follows a fault within 0.05 s more, far inside the controller timeout (0.3 s),
    # for 0.4 x the judging
    rate: 20.0
    # the simulated UWB runs at 25 Hz (0.2 s dropouts leave 20 a second or more over the 3 s
    # rate_window): below 15 the machine cannot keep the team's rates, and the team must not
    # take off, switch or fly on (on 2 shared cores the 50-drone show starved to 13-14 Hz and
    # came to a conflict in hover)
    min_pose_rate: 15.0
    # the controllers publish setpoints at 50 Hz: below 30 they fall behind, likewise
    min_setpoint_rate: 30.0
    # and a team in the air whose rates stay below those 5 s (a hold does nothing for a
    # hover) is landed (the default, said here: the show's safety net on a starved machine)
    land_after: 5.0
  rpt_controller:
    pose_timeout: 0.5
  team_controller:
    # rclpy's EventsExecutor: about half the CPU of the single-threaded one at 50 drones
    # (src/rpt_controller/README.md)
    executor: events
show:
  # the live view (markers for RViz2 / Foxglove) is not started: at 50 drones it takes the
  # 5000 poses and ground-truth states a second too, a share of the 2 cores the flight needs;
  # run `scripts/markers config/show50.yaml` by hand (or on another host) to watch
  skip: [markers]
  # filled shapes of outer radius 3.5 x 3.5 = 12.25 m: 50 drones keep 2.1 m or more apart in
  # each (1.8 m planned). The grid of homes fits inside the first circle, so the first switch
  # only spreads the team out (a smaller circle makes ORCA crowd the middle and stall).
  sequence: ['circle:scale=3.5', 'rectangle:scale=3.5', 'heart:scale=3.5', 'octagon:scale=3.5',
             'circle:scale=3.5']
