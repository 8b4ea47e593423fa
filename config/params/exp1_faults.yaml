# Faults of experiment 1 for the KRC mock (schema: vm_fri_mock/krc/faults.py). Times are mock time [s].
# A person pushes arm 1 (paper 5.1): an external torque on its shoulder and elbow joints for 1.5 s.
faults:
  - {type: torque_pulse, arm: arm1, joints: [1, 3], torque_nm: [25.0, 10.0], start_s: 8.0, duration_s: 0.5}
