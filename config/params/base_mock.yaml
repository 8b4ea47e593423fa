# Mobile-base mock (vm_fri_mock.base_mock_node, node `base_mock`): the Nomad XR4000 as a holonomic
# planar base. Publishes /base/odom (nav_msgs/Odometry, frame odom -> base_link); in mode cmd_vel it
# follows /base/cmd_vel (geometry_msgs/Twist, base frame).
#   vm-base-mock --ros-args --params-file config/params/base_mock.yaml
/**/base_mock:
  ros__parameters:
    mode: circle                    # still | circle | cmd_vel
    rate_hz: 100.0                  # [Hz] odometry rate
    frame_id: odom                  # Odometry header.frame_id
    child_frame_id: base_link       # Odometry child_frame_id (the twist is expressed in it)
    start.x: 0.0                    # [m] start pose in odom
    start.y: 0.0                    # [m]
    start.theta: 0.0                # [rad]
    # circle (vm_description.base_motion.BaseCircle, the trajectory of the offline simulation)
    circle.radius: 0.1              # [m]
    circle.period_s: 30.0           # [s] one lap
    circle.center_direction: 1.5707963267949   # [rad, odom] direction from the start point to the centre
    circle.heading: fixed           # fixed | tangent: keep theta, or turn with the path
    circle.ramp_s: 2.0              # [s] quintic speed ramp from rest
    # cmd_vel mode
    cmd_vel.timeout_s: 0.5          # [s] no command this long -> decelerate to a stop
    limits.linear_velocity: 1.0     # [m/s] norm of (vx, vy) (assumption: the URDF's planar velocity limit)
    limits.angular_velocity: 1.0    # [rad/s]
    limits.linear_acceleration: 1.0 # [m/s^2] norm (assumption; no published XR4000 numbers)
    limits.angular_acceleration: 2.0   # [rad/s^2] (assumption)
    # odometry noise: white, seeded; 0 = exact (covariance diagonals are set from these)
    noise.position: 0.0             # [m] std of x and y
    noise.heading: 0.0              # [rad] std of theta
    noise.linear_velocity: 0.0      # [m/s] std of vx and vy
    noise.angular_velocity: 0.0     # [rad/s] std of wz
    noise.seed: 0                   # integer >= 0
