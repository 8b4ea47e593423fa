"""Virtual-mechanism dual-arm control, in rooms of one job each (lowest first; test_packaging
enforces that no import points up):

* ``method``  -- the method, no ROS: mechanism, virtual robot, IK, controller, limits, trajectories,
  the command guard (supervisor, state_check) and the scenario files that configure them;
* ``bag``     -- rosbag2 MCAP directories written and read (no ROS);
* ``metrics`` -- a run's data from a bag and its scores (grasp, hold, task response);
* ``view``    -- what a person looks at: plots and the 3D scene (live and scene.mcap);
* ``tools``   -- the launcher, the offline simulation, process CPU figures;
* ``nodes``   -- the ROS 2 nodes, thin adapters: the controller, recorder, player, live view.

``errors`` (the package's one base exception) and ``paths`` (where config/ is) serve every room.
"""
