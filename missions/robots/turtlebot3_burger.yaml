# Robot profile of a ROBOTIS TurtleBot3 Burger (navexec): a small round
# differential-drive robot, with an LD06 lidar and a floor camera in place of its own
# sensors and the simulated PLC twin driving its wheels.
#
# Its navigation is the TurtleBot3's own ROS 1 files, loaded as they are (ros_params
# below; the files and where they come from are in turtlebot3_burger/README.md).
# Lengths in metres, angles in radians, times in seconds. base_link is the middle of
# the wheel axle (TurtleBot3's base_footprint, projected on the floor). Check it with
# `navexec config check missions/robots/turtlebot3_burger.yaml`; run the reference
# mission with it: `navexec run --robot missions/robots/turtlebot3_burger.yaml`.

# The ROS parameter files of this robot, relative to this file, each laid on the
# profile in this order (as `navexec config check` with the profile and then them).
ros_params:
  - turtlebot3_burger/costmap_common_params_burger.yaml   # both costmaps, as move_base.launch loads it
  - turtlebot3_burger/global_costmap_params.yaml
  - turtlebot3_burger/local_costmap_params.yaml
  - turtlebot3_burger/dwa_local_planner_params_burger.yaml
  - turtlebot3_burger/move_base_params.yaml
  - turtlebot3_burger/amcl.launch                          # AMCL's <param> tags

robot:
  name: turtlebot3_burger
  # turtlebot3_burger.urdf.xacro puts the wheels at y = +-0.080; the OpenCR firmware's
  # WHEEL_SEPARATION is 0.160.
  wheel_base: 0.160
  wheel_base_nominal: 0.160
  # WHEEL_RADIUS 0.033 in the firmware and the URDF (not calibrated: the nominal value).
  wheel_diameter: 0.066
  wheel_diameter_nominal: 0.066
  # Dynamixel XL430-W250 wheels: 4096 encoder ticks per wheel revolution, so
  # pi * 0.066 / 4096 m of travel per tick.
  encoder_scaling_factor: 5.0621e-5
  # costmap_common_params_burger.yaml's footprint (base_link a little ahead of the
  # middle: 0.041 m to the front, 0.105 m to the back and to each side).
  footprint: [[-0.105, -0.105], [-0.105, 0.105], [0.041, 0.105], [0.041, -0.105]]
  limits:
    # dwa_local_planner_params_burger.yaml: max_vel_x 0.22 m/s straight ahead, and
    # max_vel_theta 2.75 rad/s = 2 * 0.22 / 0.160, each wheel at 0.22 m/s.
    wheel_max_vel: 0.22
    # acc_lim_x of the same file (2.5 m/s^2): the wheels ramp as the planner assumes.
    wheel_acc: 2.5
    wheel_max_acc: 2.5

lidar:
  # An LD06 twin (navexec's lidar driver) where the Burger has its LDS: base_scan is at
  # (-0.032, 0, 0.172) from base_link in turtlebot3_burger.urdf.xacro. navexec reads
  # the LD06 mounted as on the reference robot, upside down with its 0 deg to the back
  # (a half turn about z), so its clockwise angles count counter-clockwise in lidar_frame.
  model: LD06
  port: /dev/ttyUSB0             # the Burger's lidar is on a USB serial adapter
  baudrate: 230400
  frame: lidar_frame
  mount:
    translation: [-0.032, 0.0, 0.172]
    rotation_xyzw: [0.0, 0.0, 1.0, 0.0]
  range_min: 0.02
  range_max: 12.0
  scan_hz: 10
  samples_per_s: 4500
  range_noise: 0.045
  blind_sectors: []              # on top of the robot: nothing of the body in its plane
  self_filter_margin: 0.0
  self_filter_depth: 0.06

camera:                          # a floor camera like the reference robot's
  device: 0
  width: 640
  height: 480
  meters_per_pixel: 0.0008125
  robot_axis_pixel: [320, 240]   # centred on base_link
  fps: 30

plc:                             # the reference robot's PLC interface (the simulated twin)
  ip: 127.0.0.1
  ams_net_id: 127.0.0.1.1.1
  port: 851
  cycle_hz: 50
  heartbeat_max_period: 0.1
  command_deadline: 0.25
  handshake_timeout: 5.0
  reconnect_backoff_min: 0.1
  reconnect_backoff_max: 1.0
  symbol_prefix: "GVL."
  reset_button_symbol: ""
  estop_auto_reset: false

executive:
  thread_switch_interval: 0.001
