# The paper's experiment 2 (section 5.2): two KUKA LWR 4 arms hold a row of 7 objects between their
# tools. Virtual mechanism: 3 prismatic joints x, y, z in the T0 frame; z is the distance between
# the tools: the grasp closes it, the release opens it (a linear move along z). While holding, the
# objects must stay together, under velocity perturbations on joints 1-4 of arm 2 (added by the
# controller during the hold, `perturbations` below). The compression-only coupling of the objects
# belongs to the KRC mock.
# Units: m, rad, s. World frame: floor, z up.
name: exp2_dual_lwr_hold
description: two LWR 4 grasp, hold and release a row of 7 objects
arms:
  arm1:
    robot: lwr4
    namespace: arm1
    base: {xyz: [0.0, 0.0, 0.6]}
    q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]
  arm2:
    robot: lwr4
    namespace: arm2
    base: {xyz: [1.5, 0.0, 0.6], rpy: [0.0, 0.0, 3.14159265358979]}
    q_init: [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]
grasp:
  T01: {xyz: [0, 0, 0], rpy: [0, 0, 0]}
  T02: {xyz: [0, 0, 0], rpy: [3.14159265358979, 0, 0]}
mechanism:
  task: joints
  joints:
    - {name: x, type: prismatic, axis: x}
    - {name: y, type: prismatic, axis: y}
    - {name: z, type: prismatic, axis: z}
  q_init: [0.0, 0.0, 0.30]               # tools 0.30 m apart: 7 objects of 0.04 m fit with 0.02 m to spare
trajectory:
  type: phased                           # deltas in task coordinates (x, y, z) [m]
  phases:
    - {name: approach, duration_s: 1.0}
    - {name: grasp, duration_s: 2.0, delta: [0.0, 0.0, -0.025]}   # 5 mm into the 0.28 m row: squeezed
    - {name: hold, duration_s: 6.0}
    - {name: release, duration_s: 2.0, delta: [0.0, 0.0, 0.025]}
    - {name: rest, duration_s: 1.0}
# paper 5.2, Fig. 9: "velocity perturbations applied on first four joints" of arm 2 while holding;
# from 1 s into the hold for 4 s, in trajectory time (vm_control/method/perturbation.py)
perturbations:
  - {arm: arm2, joints: [0, 1, 2, 3], amplitude_rad_s: 0.03, frequency_hz: 1.0, phase: hold, start_s: 1.0,
     duration_s: 4.0}
controller:
  rate_hz: 500
  priority: extended
  gains: {task_kp: 20.0, closure_kp: 20.0, closure_ko: 20.0}
  weights: {arm1: 1.0, mechanism: 1.0, arm2: 1.0}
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
        coupling: {mode: compression, stiffness_n_m: 2000.0, damping_n_s_m: 50.0, rest_length_m: 0.28}   # 7 objects x 0.04 m
    - name: fri_bridge
      namespace: arm1
      package: vm_fri_mock
      executable: vm-fri-bridge
      params_file: ../params/fri_bridge.yaml
      parameters: {port: 49938, external_decimation: 5, realtime_priority: 50}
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
