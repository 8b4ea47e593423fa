# FRI bridge (vm_fri_mock.fri_bridge_node, node `fri_bridge`), one per arm; the arm is the namespace:
#   vm-fri-bridge --ros-args -r __ns:=/arm1 --params-file config/params/fri_bridge.yaml -p port:=49938
# Per-arm values (port, krc_host) go in /arm1/fri_bridge: / /arm2/fri_bridge: sections or on the command line.
# To use a real KRC instead of the mock, change krc_host (and port if the KRL side uses another) only.
# Numeric lists take 1 value (all joints) or 7 (A1 A2 E1 A3 A4 A5 A6).
/**/fri_bridge:
  ros__parameters:
    # -- FRI link --
    bind_host: 127.0.0.1            # local address of the remote's UDP socket (loopback by default)
    port: 49938                     # [UDP port] the remote's port = the KRC's friOpen target; 0..65535 (0: any free one)
    krc_host: 127.0.0.1             # measurements are accepted from this address only (others dropped, counted)
    krc_port: 0                     # [UDP port] and from this source port only; 0 = the first one heard (latched)
                                    # valid measurements from any other source: a fault, the arm holds (fri_status source_fault)
    # -- command mode handshake with KRL (cmd.krl.int_data[index] = $FRI_FRM_INT[index+1]) --
    auto_command: true              # true | false: ask KRL for command mode when quality allows (settable at run time)
    min_command_quality: OK         # UNACCEPTABLE | BAD | OK | PERFECT: lowest quality to ask for command mode
    krl.index: 0                    # [0..15] user int carrying the request
    krl.command_value: 1            # value that requests command mode (friStart)
    krl.monitor_value: 0            # value that requests monitor mode (friStop) / acknowledges a drop
    krl.request_timeout_s: 2.0      # [s] (0, 30] a request not granted this long is withdrawn for rearm_s and repeated
    krl.rearm_s: 0.1                # [s] (0, 5] monitor_value sent after a forced drop or an ungranted request
    krl.scheme_index: -1            # [-1..15] user int carrying the control scheme for the KRL program; -1 = none
    krl.scheme_value: 30            # 10 joint position | 30 joint impedance (with scheme_index >= 0; the flags follow it)
    # -- joint impedance (cmd_flags JNTPOS|JNTSTIFF|JNTDAMP|JNTTRQ = 0x35; JNTPOS only if the KRC is in position control) --
    jnt_stiffness: [1000.0]         # [Nm/rad] nominal joint stiffness, 0..5000
    jnt_damping: [0.7]              # [1] normalised joint damping, 0..1
    # -- command guard --
    command_timeout_s: 0.05         # [s] (0, 0.2] watchdog: older velocity commands -> zero velocity (hold position)
    limits.robot: lwr4              # vm_description.robots key or URDF path: source of the position/velocity limits
    limits.position_margin: 0.0349  # [rad] kept off each URDF position limit (2 deg)
    limits.velocity_scale: 0.9      # [1] (0, 1] fraction of the URDF velocity limit
    # limits.q_min / limits.q_max [rad] and limits.dq_max [rad/s] (7 values each, within the URDF's) override the above;
    # by default they are the URDF limits with the margin/scale (LWR 4+: +-168/118 deg, 101.25 deg/s, A4 162 deg/s).
    # -- compliance policy of experiment 1 (paper 5.1): pushed -> low stiffness at once, then ramp back --
    compliance.enabled: false       # true | false
    compliance.torque_threshold: [20.0, 20.0, 15.0, 15.0, 10.0, 5.0, 5.0]   # [Nm] |est_ext_jnt_trq| that counts as a push
    compliance.low_stiffness: [50.0]   # [Nm/rad] stiffness while pushed, <= jnt_stiffness
    compliance.ramp_s: 2.0          # [s] [0, 30] linear rise from low to nominal stiffness
    compliance.hold_s: 0.2          # [s] [0, 30] torques below threshold this long before the rise starts
    # -- published data --
    joint_names: [a1, a2, e1, a3, a4, a5, a6]   # JointState names, FRI joint order
    wrench_frame_id: ''             # frame of external_wrench (the KRC's TCP frame); '' = <arm>_tcp
    external_decimation: 1          # [1..1000] publish external_joint_torques/external_wrench every N-th measurement (CPU knob)
    velocity_cutoff_hz: 0.0         # [Hz] low-pass of the finite-difference joint velocity; 0 = raw difference
    status_rate_hz: 10.0            # [Hz] fri_status rate (also published at once on a state/quality change)
    stale_after_s: 0.1              # [s] (0, 1] fri_status says fresh: false when the last measurement is older
    realtime_priority: 0            # [0..99] SCHED_FIFO priority of the FRI thread (needs root/CAP_SYS_NICE); 0 = normal;
                                    # vm-fri-bridge puts its other threads 5 below (none holding the GIL waits behind ordinary processes)
