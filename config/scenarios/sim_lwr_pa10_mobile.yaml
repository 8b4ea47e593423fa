# The paper's simulation (Likar, Nemec, Zlajpah, ICINCO 2012, section 4): a KUKA LWR 4 on a fixed
# support and a Mitsubishi PA10-7C on a Nomad XR4000 that drives a circle on the floor, winding
# wool on a spool. Virtual mechanism: 3 prismatic joints x, y, z (x0 = q0, J0 = I).
# Units: m, rad, s. World frame: floor, z up.
name: sim_lwr_pa10_mobile
description: LWR 4 (fixed) + PA10-7C on a moving Nomad XR4000, wool winding
arms:
  arm1:
    robot: lwr4
    namespace: arm1
    base: {xyz: [0.0, 0.0, 0.6]}          # on a 0.6 m support, facing +x
    # flange 0.6 m ahead and 0.5 m above the base, tool axis horizontal (+x)
    q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]
  arm2:
    robot: pa10
    namespace: arm2
    mobile_base:
      robot: xr4000                       # arm mount 0.60 m above the floor (assumption, see URDF)
      start: [1.5, 0.0, 3.14159265358979]   # x, y, theta: facing the LWR, tools 0.3 m apart
      motion: {type: circle, radius: 0.10, period_s: 20.0, center_direction: 1.5707963267949, heading: fixed, ramp_s: 2.0}
    q_init: [0.0054, 0.2713, -0.0062, 1.8487, -0.0011, -0.5492, 0.0026]   # a guess; closed by IK at start
grasp:
  T01: {xyz: [0, 0, 0], rpy: [0, 0, 0]}               # the mechanism base is arm 1's flange
  T02: {xyz: [0, 0, 0], rpy: [3.14159265358979, 0, 0]} # arm 2's flange faces arm 1's: Rx(pi)
mechanism:
  task: joints
  joints:
    - {name: x, type: prismatic, axis: x}
    - {name: y, type: prismatic, axis: y}
    - {name: z, type: prismatic, axis: z}
  q_init: [0.0, 0.0, 0.3]                 # the wool guide 0.3 m along the spool axis
trajectory:
  type: wool_winding                      # in the T0 frame: circle in x-y, back and forth along z
  radius: 0.05
  period_s: 4.0
  z_amplitude: 0.10
  z_period_s: 20.0
  ramp_s: 1.0
controller:
  rate_hz: 500
  priority: extended                      # extended (paper eq. 28) | strict (closure first)
  gains: {task_kp: 20.0, closure_kp: 20.0, closure_ko: 20.0}   # [1/s]
  weights: {arm1: 1.0, mechanism: 1.0, arm2: 1.0}             # diagonal of W
  damping: {sigma_threshold: 0.04, damping_max: 0.04}
  nullspace: {rest_gain: 1.0, limit_gain: 5.0}                # [1/s]
  limit_margin: 0.1                                           # [rad]
# The node suite (vm-launch; schema in vm_control/tools/launch_spec.py). Paths are relative to this file.
launch:
  nodes:
    # Both arms at the KRC's highest joint stiffness (5000 Nm/rad): the paper's simulation is kinematic
    # (ideal tracking) and the PA10 a position-servoed arm, so the stiffest impedance is the closer model.
    # Measured against the mock's arm model at 1000 Nm/rad instead: twice the closure error in steady
    # motion (0.26 against 0.12 mm), and 0.30 s instead of 0.18 s to get back within 2 mm after a 0.1 s
    # hold while the base drove on; the in-process test's task RMS 0.42-0.61 against 0.20-0.36 mm.
    # external_decimation 25: the estimated external torques and wrench at 20 Hz (nothing in this
    # scenario reacts to them: no compliance, no push); at 100 Hz their 400 deliveries a second cost
    # about 4 % of a core at the per-message costs measured here (publish and the recorder's take)
    - name: fri_bridge
      namespace: arm1
      package: vm_fri_mock
      executable: vm-fri-bridge
      params_file: ../params/fri_bridge.yaml
      parameters: {port: 49938, external_decimation: 25, realtime_priority: 50, jnt_stiffness: [5000.0]}
    - name: fri_bridge
      namespace: arm2
      package: vm_fri_mock
      executable: vm-fri-bridge
      params_file: ../params/fri_bridge.yaml
      parameters: {port: 49939, external_decimation: 25, realtime_priority: 50, jnt_stiffness: [5000.0], limits: {robot: pa10}, joint_names: [s1, s2, s3, e1, e2, w1, w2]}
    - name: base_mock
      package: vm_fri_mock
      executable: vm-base-mock
      params_file: ../params/base_mock.yaml
      parameters:
        mode: circle
        start: {x: 1.5, y: 0.0, theta: 3.14159265358979}
        circle: {radius: 0.10, period_s: 20.0, center_direction: 1.5707963267949, heading: fixed, ramp_s: 2.0}
    - name: vm_controller
      package: vm_control
      executable: vm-controller
      # SCHED_FIFO ticks between the KRC mock (60) and the bridges' answer path (50) above and the
      # bridges' other threads (45) below: measured, at normal priority 12 % of the ticks came too
      # late for their 2 ms slot (441 commands/s), at 48: 481/s, no FRI drops (ignored without root)
      parameters: {scenario_file: $(scenario), realtime_priority: 48}
      required: true
    # The KRC mock starts last: its measurements begin when the bridges and the recorder have started,
    # so the bag holds every joint state a bridge publishes (started first, the recorder matched arm 2's
    # bridge 2.3 s into the run and missed 1125 states).
    - name: fri_mock                      # KRC mock for both arms (the PA10 speaks FRI here: simulation only)
      package: vm_fri_mock
      executable: vm-fri-mock
      parameters:
        arms: [arm1, arm2]
        cycle_s: 0.002                    # [s] FRI cycle (friOpen(2))
        arm1: {robot: lwr4, remote_port: 49938, base: {xyz: [0.0, 0.0, 0.6]},
               q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]}
        arm2: {robot: pa10, remote_port: 49939, base: {xyz: [1.5, 0.0, 0.6], rpy: [0.0, 0.0, 3.14159265358979]},
               q_init: [0.0054, 0.2713, -0.0062, 1.8487, -0.0011, -0.5492, 0.0026]}
        # tolerate scheduling stalls of this shared 2-core machine: a 20 ms gap in the answers (10 of the
        # 100-cycle window) keeps the link OK, so the controller bridges it instead of stopping both arms
        quality: {ok_miss_rate: 0.15, bad_miss_rate: 0.5}
        realtime_priority: 60             # SCHED_FIFO for the KRC cycle (ignored, with a warning, without root)
