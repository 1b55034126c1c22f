# A large mown field: few obstacles, far from the paper scenarios' track (0..4 m, 0..4 m).
# Lengths in metres (map ENU), yaw in radians; see quadftc_ros/core/world.py for the format.
name: open_field
description: "Open grass field, 200 m x 200 m, a tree, a shed, a fence and one person"
ground:
  extent: [-100.0, 100.0, -100.0, 100.0]
  height: 0.0
obstacles:
  - {name: oak, shape: cylinder, center: [10.0, 8.0], radius: 2.0, height: 8.0}
  - {name: shed, shape: box, center: [-15.0, -10.0], size: [5.0, 4.0], yaw: 0.4, height: 3.0}
  - {name: fence, shape: box, center: [0.0, -12.0], size: [15.0, 0.3], yaw: 0.0, height: 1.2}
people:
  - {name: walker, center: [-6.0, 3.0], radius: 0.3, height: 1.8}
