# A yard paved over by a 1 m concrete slab, 60 m x 38 m, with free ground only north of it
# (y > 8 m): a vehicle flying over the slab sees no free site (issue 17.7; the graph test
# test/integration/test_supervisor_graph.py::test_no_free_site_in_view_searches_and_lands_
# on_the_ground_not_on_the_slab). The sim's contact model stands a vehicle on its top or
# stops one flying into its side; the supervisor's camera sees its top as an obstacle.
# Lengths in metres (map ENU); see quadftc_ros/core/world.py for the format.
name: slab_yard
description: "A 1 m slab (x -20..40 m, y -30..8 m) with free ground to its north"
ground:
  extent: [-40.0, 60.0, -50.0, 40.0]
  height: 0.0
obstacles:
  - {name: slab, shape: box, center: [10.0, -11.0], size: [60.0, 38.0], yaw: 0.0, height: 1.0}
