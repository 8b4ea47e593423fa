"""Virtual-mechanism dual-arm control.

The kinematics and IK modules (mechanism, virtual_robot, ik, controller, trajectories) import
numpy, pinocchio and vm_description (the robot models, the base's circle) only; ROS lives in the
node modules.
"""
