# The reference mission (mission.md, "The robot's final test"), in the lab world.
#
# The robot stands on point 1 with no idea where it is; the code on the floor there
# gives its pose. A person shows the camera a code with the goal at point 2; at 2, 3
# and 4 a code on the floor gives the next goal, the last one back at point 1, where
# the tour ends. On the way it avoids the lab's furniture and two people walking.
mission: reference-qr-tour
description: localise from the floor code at point 1, then follow goal codes 1-2-3-4-1
world: worlds/lab/lab.yaml
seed: 0
max_time: 900

steps:
  - localise_qr: {timeout: 60, search: turn}
  - qr_tour:
      first_goal: shown        # a person shows the camera the first goal
      until: return_to_start   # the tour ends back at the code it started from
      fetch_timeout: 40
      leg_timeout: 300

recovery:
  behaviours: [clear_costmap, manoeuvre, spin_90, wait, back_up, manoeuvre, spin_360,
               closest_reachable]
  budget: 8
  clear_radius: 3.0
  wait_time: 5.0
