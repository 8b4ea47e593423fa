"""Virtual-mechanism dual-arm control.

The kinematics and IK modules (robots, mechanism, virtual_robot, ik, controller, trajectories)
import numpy and pinocchio only; ROS lives in the node modules.
"""
