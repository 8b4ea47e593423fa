"""What the controller (vm_control) and the FRI driver side (vm_fri_mock) both read.

The robots' URDFs and models with their limits (robots), the mobile base's motion (base_motion),
the quintic blends every trajectory starts with (ramps), pose helpers (frames), the error family
(errors). numpy and pinocchio only: imports neither vm_control, vm_fri_mock nor any ROS package.
"""
