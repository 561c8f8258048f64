# A mission that may need its recoveries: the tight passage of the lab (leg 2 -> 3)
# and the east room's door are blocked by carts for the first 45 s (the world file
# lab_blocked.yaml); the robot must clear, look around and wait, then go through, or
# go round by the north corridor and the door, which is open by the time it gets there.
mission: recoveries
description: the lab's tight passage and door blocked for 45 s, then open
world: worlds/lab/lab_blocked.yaml
seed: 0
max_time: 600

steps:
  - localise_qr: {timeout: 60}
  - goto: {pose: [4.6, 2.55, 0.0], frame: map, timeout: 120}
  - goto: {pose: [9.3, 2.55, 0.0], frame: map, timeout: 300}

recovery:
  behaviours: [clear_costmap, wait, manoeuvre, spin_90, back_up, wait, manoeuvre, spin_360,
               closest_reachable]
  budget: 9
  wait_time: 6.0
