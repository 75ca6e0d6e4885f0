# Fleet of n = 4 identical car-like robots from the paper (Cariou et al.).
vehicle:                       # the robot model, shared by every robot
  wheelbase_m: 1.2             # L, wheelbase (m)
  max_steer_deg: 30            # δFmax, front steering angle limit (deg)
  max_steer_rate_deg_s: 45     # ωFmax, front steering rate limit (deg/s)
  max_speed_m_s: 3.5           # VRmax, robot speed limit (m/s)
  working_width_m: 1.0         # d, working width = spacing between neighbouring robots (m)
  max_accel_m_s2: 1.0          # longitudinal acceleration limit (m/s²)
plan:                          # how the virtual robot at the fleet centre is planned
  speed_m_s: 2.0               # cruise speed of the virtual robot (m/s)
  max_steer_deg: 18            # extra steering cap on the virtual robot, tighter for larger n (deg)
  maneuver: formation          # formation | realign-during | realign-before | independent | auto
  turn: auto                   # headland turn: auto | loop | flat | shifted
  headland_m: auto             # headland width (m) the U-turns use; auto = the shallowest that fits
  work_headland: true          # after the mainland, work the headland in rounds along the boundary
  waypoint_tolerance_m: 0.1    # largest distance between the mission polyline and the planned curve (m)
  max_mission_items: 655       # most mission items one robot's autopilot can hold
robots:                        # left to right, looking along the driving direction; sysid = MAVLink system id
  - {name: r1, sysid: 1, connection: "tcp:127.0.0.1:5760"}
  - {name: r2, sysid: 2, connection: "tcp:127.0.0.1:5770"}
  - {name: r3, sysid: 3, connection: "tcp:127.0.0.1:5780"}
  - {name: r4, sysid: 4, connection: "tcp:127.0.0.1:5790"}
