# The paper's experiment 1 (section 5.1): two KUKA LWR 4 arms, FRI joint-stiffness mode, W = I,
# winding wool on a spool. Virtual mechanism: 3 prismatic joints x, y, z (x0 = q0, J0 = I).
# (The push on arm 1 and the compliance policy belong to the KRC mock and the FRI bridge.)
# Units: m, rad, s. World frame: floor, z up.
name: exp1_dual_lwr_wool
description: two LWR 4, wool winding, W = I
arms:
  arm1:
    robot: lwr4
    namespace: arm1
    base: {xyz: [0.0, 0.0, 0.6]}
    q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]
  arm2:
    robot: lwr4
    namespace: arm2
    base: {xyz: [1.5, 0.0, 0.6], rpy: [0.0, 0.0, 3.14159265358979]}   # facing arm 1
    q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]  # a guess; closed by IK
grasp:
  T01: {xyz: [0, 0, 0], rpy: [0, 0, 0]}
  T02: {xyz: [0, 0, 0], rpy: [3.14159265358979, 0, 0]}
mechanism:
  task: joints
  joints:
    - {name: x, type: prismatic, axis: x}
    - {name: y, type: prismatic, axis: y}
    - {name: z, type: prismatic, axis: z}
  q_init: [0.0, 0.0, 0.3]
trajectory:
  type: wool_winding
  radius: 0.05
  period_s: 4.0
  z_amplitude: 0.10
  z_period_s: 20.0
  ramp_s: 1.0
controller:
  rate_hz: 500
  priority: extended
  gains: {task_kp: 20.0, closure_kp: 20.0, closure_ko: 20.0}   # [1/s]
  weights: {arm1: 1.0, mechanism: 1.0, arm2: 1.0}             # W = I, as in the paper
  damping: {sigma_threshold: 0.04, damping_max: 0.04}
  nullspace: {rest_gain: 1.0, limit_gain: 5.0}
  limit_margin: 0.1
# The node suite (vm-launch; schema in vm_control/tools/launch_spec.py). Paths are relative to this file.
launch:
  nodes:
    - name: fri_mock                      # KRC mock for both LWR 4 (joint impedance mode)
      package: vm_fri_mock
      executable: vm-fri-mock
      parameters:
        arms: [arm1, arm2]
        cycle_s: 0.002                    # [s] FRI cycle (friOpen(2))
        arm1: {robot: lwr4, remote_port: 49938, base: {xyz: [0.0, 0.0, 0.6]},
               q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]}
        arm2: {robot: lwr4, remote_port: 49939, base: {xyz: [1.5, 0.0, 0.6], rpy: [0.0, 0.0, 3.14159265358979]},
               q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]}
        # tolerate scheduling stalls of this shared 2-core machine: a 20 ms gap in the answers (10 of the
        # 100-cycle window) keeps the link OK, so the controller bridges it instead of stopping both arms
        quality: {ok_miss_rate: 0.15, bad_miss_rate: 0.5}
        realtime_priority: 60             # SCHED_FIFO for the KRC cycle (ignored, with a warning, without root)
        faults_file: $(config)/params/exp1_faults.yaml
    - name: fri_bridge
      namespace: arm1
      package: vm_fri_mock
      executable: vm-fri-bridge
      params_file: ../params/fri_bridge.yaml
      # pushed, arm 1 drops to 550 Nm/rad at once and ramps back to 1000 (the controller meanwhile
      # commands it without tracking it: no windup, no ringing on release); 550: the 25 Nm push moves
      # the task by ~30 mm, as the push of the paper's Fig. 6
      parameters: {port: 49938, external_decimation: 5, realtime_priority: 50, compliance: {enabled: true, low_stiffness: [550.0]}}
    - name: fri_bridge
      namespace: arm2
      package: vm_fri_mock
      executable: vm-fri-bridge
      params_file: ../params/fri_bridge.yaml
      parameters: {port: 49939, external_decimation: 5, realtime_priority: 50}
    - name: vm_controller
      package: vm_control
      executable: vm-controller
      # SCHED_FIFO ticks between the KRC mock (60) and the bridges' answer path (50) above and the
      # bridges' other threads (45) below: measured, at normal priority 12 % of the ticks came too
      # late for their 2 ms slot (441 commands/s), at 48: 481/s, no FRI drops (ignored without root)
      parameters: {scenario_file: $(scenario), realtime_priority: 48}
      required: true
