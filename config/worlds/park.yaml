# A city park around the emergency-landing demo's survey track (0,0) -> (12,0) -> (12,12) ->
# (0,12) at 8 m: trees, benches, a pavilion, a wall, a kiosk and people walking, with free
# lawn between them. The take-off point (0, 0) has 3 m of free ground around it.
# Lengths in metres (map ENU), yaw in radians; see quadftc_ros/core/world.py for the format.
name: park
description: "City park, 70 m x 70 m: trees, benches, pavilion, wall, kiosk, six people"
ground:
  extent: [-30.0, 40.0, -30.0, 40.0]
  height: 0.0
obstacles:
  - {name: tree_1, shape: cylinder, center: [6.0, 4.0], radius: 1.5, height: 7.0}
  - {name: tree_2, shape: cylinder, center: [10.0, -5.0], radius: 2.0, height: 8.0}
  - {name: tree_3, shape: cylinder, center: [16.0, 7.0], radius: 1.8, height: 6.0}
  - {name: tree_4, shape: cylinder, center: [4.0, 14.0], radius: 1.5, height: 7.0}
  - {name: tree_5, shape: cylinder, center: [-6.0, 6.0], radius: 2.0, height: 9.0}
  - {name: pavilion, shape: box, center: [22.0, 2.0], size: [8.0, 6.0], yaw: 0.2, height: 4.0}
  - {name: bench_1, shape: box, center: [9.0, 9.0], size: [2.0, 0.6], yaw: 0.5, height: 0.5}
  - {name: bench_2, shape: box, center: [13.0, 15.0], size: [2.0, 0.6], yaw: -0.3, height: 0.5}
  - {name: wall, shape: box, center: [0.0, -10.0], size: [20.0, 0.4], yaw: 0.0, height: 1.5}
  - {name: kiosk, shape: box, center: [-8.0, -4.0], size: [3.0, 3.0], yaw: 0.0, height: 3.0}
people:
  - {name: person_1, center: [12.0, 3.0]}
  - {name: person_2, center: [3.0, 7.0]}
  - {name: person_3, center: [8.0, 12.0]}
  - {name: person_4, center: [15.0, 10.5]}
  - {name: person_5, center: [-3.0, -5.0]}
  - {name: person_6, center: [18.0, 12.0]}
