# Mobile-base mock (vm_fri_mock.base_mock_node, node `base_mock`): the Nomad XR4000 as a holonomic
# planar base. Publishes /base/odom (nav_msgs/Odometry, frame odom -> base_link). It moves only while
# the cell's controller runs the task: while the newest /base/motion_enable (std_msgs/Bool, the
# controller's 100 Hz heartbeat) is true and younger than heartbeat.timeout_s; false or stale, it
# decelerates to rest within limits.* and holds, the circle's clock paused (before the first true it
# stays at start, the circle not started); true again, the circle resumes at its paused phase,
# re-anchored at the rest pose, ramped. While enabled it follows /base/cmd_vel (geometry_msgs/Twist,
# base frame) in every mode, within limits.*. In modes circle and still a Twist overrides the circle
# while Twists keep coming (a zero one -- the controller's stop when it loses an arm -- decelerates the
# base to rest within the acceleration limits; the circle's clock pauses); cmd_vel.timeout_s after the
# last one the base rests and the circle resumes at its paused phase, re-anchored at the rest pose, its
# clock ramped up over circle.ramp_s (longer if the limits need it). A non-finite Twist is refused,
# counted, and stops the base like a zero one.
#   vm-base-mock --ros-args --params-file config/params/base_mock.yaml
/**/base_mock:
  ros__parameters:
    mode: circle                    # still | circle | cmd_vel (cmd_vel: nothing but /base/cmd_vel moves it)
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
    circle.ramp_s: 2.0              # [s] quintic speed ramp from rest (at the start and on resuming)
    # /base/motion_enable, the cell's heartbeat: after the last true the base travels at most
    # v (timeout + 1/rate_hz) + v^2 / (2 limits.linear_acceleration) (3.9 mm at the scenario's circle)
    heartbeat.required: true        # true | false: false = move without a controller (the mock alone)
    heartbeat.timeout_s: 0.05       # [s] 0.04 .. 1.0; a true enable older than this holds the base (the bridges' watchdog)
    # /base/cmd_vel, in every mode while enabled (limits apply to commands and stops, not to the circle itself)
    cmd_vel.timeout_s: 0.5          # [s] no command this long -> decelerate to a stop; circle/still: then resume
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
