# A village street: houses, hedges, parked cars and people, little free ground. A hard case
# for landing-site selection (free patches between obstacles are small).
# Lengths in metres (map ENU), yaw in radians; see quadftc_ros/core/world.py for the format.
name: village
description: "Village street, 60 m x 60 m: houses, hedges, cars, a church, five people"
ground:
  extent: [-30.0, 30.0, -30.0, 30.0]
  height: 0.0
obstacles:
  - {name: house_1, shape: box, center: [8.0, 8.0], size: [8.0, 7.0], yaw: 0.0, height: 7.0}
  - {name: house_2, shape: box, center: [-9.0, 8.0], size: [9.0, 6.0], yaw: 0.1, height: 6.5}
  - {name: house_3, shape: box, center: [9.0, -9.0], size: [7.0, 7.0], yaw: -0.2, height: 8.0}
  - {name: church, shape: box, center: [-10.0, -10.0], size: [10.0, 6.0], yaw: 0.3, height: 12.0}
  - {name: hedge_1, shape: box, center: [0.0, 14.0], size: [16.0, 1.0], yaw: 0.0, height: 1.8}
  - {name: hedge_2, shape: box, center: [16.0, 0.0], size: [1.0, 14.0], yaw: 0.0, height: 1.8}
  - {name: car_1, shape: box, center: [3.0, -3.5], size: [4.5, 1.8], yaw: 0.0, height: 1.5}
  - {name: car_2, shape: box, center: [-4.0, -3.5], size: [4.5, 1.8], yaw: 0.05, height: 1.5}
  - {name: car_3, shape: box, center: [-3.0, 3.5], size: [4.5, 1.8], yaw: 3.1, height: 1.5}
  - {name: lamp_1, shape: cylinder, center: [5.0, 2.5], radius: 0.15, height: 5.0}
  - {name: lamp_2, shape: cylinder, center: [-7.0, 2.5], radius: 0.15, height: 5.0}
  - {name: tree, shape: cylinder, center: [20.0, 15.0], radius: 2.5, height: 9.0}
people:
  - {name: person_1, center: [1.0, 1.0]}
  - {name: person_2, center: [-1.5, -1.0]}
  - {name: person_3, center: [6.0, -0.5]}
  - {name: person_4, center: [12.0, 3.0]}
  - {name: person_5, center: [-14.0, 0.0]}
