# Sensitivity of experiment 1 to the adaptation gain L_k (docs/experiments.md, "L_k"):
# from 1.2e-9 to 1e-5 (the printed value), 8 seeds each.
#   microhands sweep examples/sweeps/exp1_L_k.yaml --out lk
base: exp1
vary:
  controller.L_k:
    - [1.2e-9, 1.2e-9]
    - [1.2e-8, 1.2e-8]
    - [1.2e-7, 1.2e-7]
    - [1.2e-6, 1.2e-6]
    - [1.0e-5, 1.0e-5]
seeds: 8
measures: [claims, success, time_to_region_s, min_inter_hand_distance_um, max_grasp_drift_um]
