# The paper's experiment 2 (section 5.2): two KUKA LWR 4 arms hold a row of 7 objects between their
# tools. Virtual mechanism: 3 prismatic joints x, y, z in the T0 frame; z is the distance between
# the tools: the grasp closes it, the release opens it (a linear move along z). While holding, the
# objects must stay together. (The velocity perturbations on joints 1-4 of arm 2 and the
# compression-only coupling of the objects belong to the KRC mock.)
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
    - {name: grasp, duration_s: 2.0, delta: [0.0, 0.0, -0.02]}
    - {name: hold, duration_s: 6.0}
    - {name: release, duration_s: 2.0, delta: [0.0, 0.0, 0.02]}
    - {name: rest, duration_s: 1.0}
controller:
  rate_hz: 500
  priority: extended
  gains: {task_kp: 20.0, closure_kp: 20.0, closure_ko: 20.0}
  weights: {arm1: 1.0, mechanism: 1.0, arm2: 1.0}
  damping: {sigma_threshold: 0.04, damping_max: 0.04}
  nullspace: {rest_gain: 1.0, limit_gain: 5.0}
  limit_margin: 0.1
