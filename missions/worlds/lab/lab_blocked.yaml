# The lab world with its tight passage and the east room's door blocked for the
# first 45 s (missions/recoveries.yaml): no way from point 2 to point 3 until then.
# Otherwise the lab world of the reference mission (navexec simulator).
#
# A lab of 12 m x 9 m inside its walls (map: lab_map.yaml, drawn from
# hardware/sim/lab_world.py; regenerate with `python -m hardware.sim.lab_world
# missions/worlds/lab`). Frames: map, metres, radians.
#
# The mission: the robot stands on point 1 with its localisation wrong; the code on
# the floor there gives its pose. A person shows the camera the goal at point 2
# (shown_codes). At 2, 3 and 4 a code on the floor gives the goal at the next point:
# 2 -> 3 goes through the one tight passage (0.95 m wide, 1.5 m long, through the
# shelving at x 6.0 .. 7.5), 3 -> 4 leaves the east room by its door, and 4 -> 1, the
# longest leg, winds round the desk rows of the west half. Two people walk across
# the routes.
name: lab-blocked
description: reference-mission lab, 12 m x 9 m, one tight passage, four floor codes
seed: 4
map: lab_map.yaml

# True pose of base_link at the start: on point 1, so its code is under the camera.
robot_start: [1.53, 1.47, 0.05]

points:
  "1": [1.5, 1.5, 0.0]
  "2": [4.6, 2.55, 0.0]
  "3": [9.3, 2.55, 0.0]
  "4": [10.6, 7.0, 3.1416]

# Codes lie where the robot stops, facing the way it arrives (the camera looks down
# at the robot's axis).
codes:
  - text: "initial_pos 1.5 1.5 0"
    pose: [1.5, 1.5, 0.0]
    size: 0.06
  - text: "goal 9.3 2.55 0 map"
    pose: [4.6, 2.55, 0.0]
    size: 0.06
  - text: "goal 10.6 7.0 3.1416 map"
    pose: [9.3, 2.55, 0.0]
    size: 0.06
  - text: "goal 1.5 1.5 0 map"
    pose: [10.6, 7.0, 3.1416]
    size: 0.06

# Shown to the camera by a person while the robot stands on point 1.
shown_codes:
  - "goal 4.6 2.55 0 map"

# Things in the lab that the map does not know about.
obstacles:
  - name: box
    polygon: [[0.9, 4.8268], [1.1732, 5.1], [0.9, 5.3732], [0.6268, 5.1]]
  - name: trolley
    rect: [8.0, 7.8, 8.6, 8.3]
  - name: cart_in_passage
    rect: [6.3, 2.1, 6.9, 2.95]
    active: [0.0, 45.0]
  - name: cart_in_door
    rect: [10.3, 4.0, 11.9, 4.5]
    active: [0.0, 45.0]

people:
  - name: alice          # walks along the corridor between the desk rows (leg 4 -> 1)
    radius: 0.25
    speed: 0.6
    mode: pingpong
    start_delay: 5.0
    path: [[2.0, 5.1], [6.5, 5.1]]
  - name: bob            # crosses the east room (the routes of legs 2 -> 3 and 3 -> 4),
                         # turning 0.7 m short of the door (pacing in the doorway he
                         # would block the long robot, which must turn there)
    radius: 0.25
    speed: 0.8
    mode: pingpong
    start_delay: 0.0
    path: [[10.3, 1.3], [10.3, 3.3]]
