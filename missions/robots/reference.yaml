# Robot profile of the reference robot (navexec).
#
# Lengths in metres, angles in radians, times in seconds, unless a comment says
# otherwise. Frames follow REP-103 / REP-105 (map -> odom -> base_link; base_link is
# the middle of the driven axle). Load it with nav_stack.config.load_profile; check
# it with `navexec config check missions/robots/reference.yaml`.
#
# robot / lidar / camera / plc: what the machine is. Anything left out takes these
# reference values. navigation: the ROS 1 parameters under their ROS names and
# meanings (costmap_2d, global_planner, dwa_local_planner, amcl, move_base); anything
# left out takes the ROS default. The values are those of reference_params.yaml.

robot:
  name: reference
  wheel_base: 0.54538            # distance between the driven wheels, calibrated
  wheel_base_nominal: 0.550      # by design
  wheel_diameter: 0.101          # effective diameter after calibration
  wheel_diameter_nominal: 0.100  # by design
  # Wheel travel per encoder increment, in METRES per increment (the PLC's figure is
  # 0.015340 mm per increment), at the nominal diameter; the calibrated travel is
  # encoder_scaling_factor * wheel_diameter / wheel_diameter_nominal.
  encoder_scaling_factor: 1.534e-5
  # Outline of the body in base_link. The rotation axis is near the front edge, so the
  # robot sweeps a large area when it turns.
  footprint: [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
              [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
              [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
              [-0.662, 0.115], [-0.662, 0.32]]
  limits:                        # per wheel, set in the motion controller
    wheel_max_vel: 0.5           # m/s
    wheel_acc: 0.5               # m/s^2, the controller's default ramp
    wheel_max_acc: 1.0           # m/s^2
  # The planner limits derived from these (60 % of the power to translation, 40 % to
  # rotation) are in navigation.DWAPlannerROS.

lidar:
  model: LD06
  port: /dev/ttyAMA0
  baudrate: 230400               # 8N1; the sensor streams by itself
  frame: lidar_frame
  mount:                         # base_link -> lidar_frame
    translation: [0.0958, 0.0, 0.0742]
    # Upside down with its 0 deg to the back: together a 180 deg turn about z.
    rotation_xyzw: [0.0, 0.0, 1.0, 0.0]
  range_min: 0.02
  range_max: 12.0
  scan_hz: 10                    # turns per second (the LD06 runs at 5..13 Hz)
  samples_per_s: 4500
  range_noise: 0.045             # one standard deviation
  median_scans: 1                # scans the monitor's median pools per ray (3: fewer misses, more contacts)
  blind_sectors: []              # [[start, end], ...] in lidar_frame, rad; hidden by the body
  self_filter_margin: 0.0        # returns inside the footprint (or this close outside) are the robot
  # navexec: ... except those less than this far inside it. With the LD06's +-45 mm an
  # obstacle touching the body reads partly inside it; the collision monitor must see it.
  self_filter_depth: 0.06

camera:                          # looking straight down at the floor
  device: 0                      # index, or a path such as /dev/video0
  width: 640                     # px
  height: 480                    # px
  meters_per_pixel: 0.0008125    # scale on the floor (640 px = 0.52 m)
  robot_axis_pixel: [320, 258]   # pixel (u, v) where the rotation axis appears
  fps: 30

plc:                             # TwinCAT 3 PLC, reached over ADS
  # Placeholders that reach the built-in simulator: set your PLC's address here.
  ip: 127.0.0.1
  ams_net_id: 127.0.0.1.1.1      # a.b.c.d.1.1
  port: 851                      # ADS port of the PLC program
  cycle_hz: 50                   # command / odometry exchange rate
  heartbeat_max_period: 0.1      # ros_coms must toggle within the PLC's 150 ms watchdog
  command_deadline: 0.25         # an older command is replaced by zero velocity
  handshake_timeout: 5.0         # time allowed for ros_ready after ros_start
  reconnect_backoff_min: 0.1
  reconnect_backoff_max: 1.0      # keeps reconnection within 2 s of the PLC coming back
  symbol_prefix: "GVL."
  # After an emergency stop the robot stays stopped until a deliberate reset: navexec
  # reset, or a rising edge of this PLC variable if a reset button is wired to one.
  reset_button_symbol: ""        # e.g. GVL.estop_reset; empty: none wired
  estop_auto_reset: false        # true only on a test bench: re-arms by itself

executive:                       # the navigation computer's process
  thread_switch_interval: 0.001  # s: longest wait for the interpreter lock (Python: 0.005)

navigation:
  costmap_common:
    footprint: [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
                [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
                [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
                [-0.662, 0.115], [-0.662, 0.32]]
    inflation_radius: 1.0        # 0.55 in the first configuration
    # navexec, not ROS: weigh the lidar's evidence before marking a cell (a return
    # adds, a ray through the cell takes away). The LD06's range error (about
    # +-45 mm) otherwise puts marks inside the lab's 0.95 m passage, where the long
    # robot has 13 cm each side, and closes it.
    marking_confirmations: 3
    cost_scaling_factor: 6.0     # 10.0 in the first configuration
    track_unknown_space: true
    footprint_clearing_enabled: true
    observation_sources: laser_scan_sensor
    laser_scan_sensor: {sensor_frame: lidar_frame, data_type: LaserScan,
                        marking: true, clearing: true, obstacle_range: 4.0, raytrace_range: 4.0}

  # The robot's file also set what navexec does not use (`navexec config check` on
  # reference_params.yaml says why for each): the topic /LiDAR/LD06 above, the costmaps'
  # publish_frequency (1.0 and 2.0), amcl's transform_tolerance 1.0 and
  # gui_publish_rate 2.0, and an 8 m x 8 m rolling global costmap (navexec's global
  # costmap is the whole map).
  global_costmap:
    global_frame: map
    robot_base_frame: base_link
    update_frequency: 5.0
    static_map: true
    resolution: 0.05

  local_costmap:
    global_frame: odom
    robot_base_frame: base_link
    update_frequency: 10.0
    # navexec's choice (the robot's file said false): the map's walls go into the
    # local costmap too, placed through map -> odom. The lidar cannot see beside its
    # wheels (limitation 3) and grazing rays thin a corner's cells, so without the map
    # the side of the body could clip a shelf corner the map knows.
    static_map: true
    rolling_window: true
    width: 4.0
    height: 4.0
    resolution: 0.025            # the file on the robot said 0.05; the tuning chose 0.025

  GlobalPlanner:
    lethal_cost: 253
    neutral_cost: 55.0
    cost_factor: 0.8
    orientation_mode: 0          # none

  DWAPlannerROS:
    # v_max = 0.6 * wheel_max_vel; omega_max = 0.4 * 2 * wheel_max_vel / wheel_base = 0.7
    # (the file on the robot used 0.5 rad/s with acc_lim_th 0.7).
    acc_lim_x: 0.3
    acc_lim_y: 0.0
    acc_lim_th: 0.7
    max_vel_trans: 0.3
    min_vel_trans: 0.01
    max_vel_x: 0.3
    min_vel_x: -0.3
    max_vel_y: 0.0
    min_vel_y: 0.0
    max_vel_theta: 0.5
    min_vel_theta: 0.01
    holonomic_robot: false
    yaw_goal_tolerance: 0.05
    xy_goal_tolerance: 0.05
    short_horizon_retries: 2     # navexec: 4 s rollouts all collide -> try 2 s, then 1 s
    escape_margin: 0.06          # navexec: a robot that finds itself "in collision" can move off
    goal_aim: 0.6                # navexec: stop within 3 cm / 0.03 rad, judged at 5 cm / 0.05
    # navexec: check the turn to the goal's heading only as far as it goes (ROS rolls
    # it out over sim_time, 110 degrees and more: the long body was refused a 9 degree
    # turn in a 1.5 m corridor)
    goal_rotation_check: heading_error
    latch_xy_goal_tolerance: false
    # The tuning reported sim_time 2.0, vx_samples 10, vth_samples 25 and a 10 Hz
    # controller; the file on the robot had the heavier set below.
    sim_time: 4.0
    vx_samples: 20
    vth_samples: 40
    controller_frequency: 5.0
    sim_granularity: 0.075
    # navexec, not ROS: with ROS's absolute obstacle cost the long robot stops in
    # front of a tight passage (being in it costs the full 0.01 x 253 penalty, more than
    # the goal critics gain in one window: mission.md limitation 1). Scoring only the
    # cost beyond what the global plan pays there gets it through.
    plan_relative_obstacle_cost: true

  amcl:
    odom_frame_id: odom
    base_frame_id: base_link
    global_frame_id: map
    tf_broadcast: true
    odom_model_type: diff-corrected
    odom_alpha1: 0.005
    odom_alpha2: 0.005
    odom_alpha3: 0.010
    odom_alpha4: 0.005
    laser_max_beams: 30
    min_particles: 100
    max_particles: 5000
    kld_err: 0.05
    kld_z: 0.99
    laser_model_type: likelihood_field
    laser_z_hit: 0.95
    laser_z_rand: 0.05
    laser_sigma_hit: 0.045
    laser_likelihood_max_dist: 2.0
    update_min_d: 0.2
    update_min_a: 0.5
    resample_interval: 2
    recovery_alpha_slow: 0.0     # augmented MCL off
    recovery_alpha_fast: 0.0

  move_base:
    # navexec's choices where the robot's file had no move_base section (ROS's defaults
    # would plan once per goal and never check progress): replan at 1 Hz while
    # following the path, as Nav2's navigator does, so people and marks seen on the way
    # are planned around; and go to recovery when the robot has not moved 0.2 m in 20 s.
    planner_frequency: 1.0
    oscillation_timeout: 20.0
    oscillation_distance: 0.2
