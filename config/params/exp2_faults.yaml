# Faults of experiment 2 for the KRC mock (schema: vm_fri_mock/krc/faults.py). Times are mock time [s].
# Velocity perturbations on the first four joints of arm 2 while the objects are held (paper 5.2, Fig. 9).
faults:
  - {type: velocity_perturbation, arm: arm2, joints: [0, 1, 2, 3], amplitude_rad_s: 0.03, frequency_hz: 1.0,
     start_s: 5.0, duration_s: 4.0}
