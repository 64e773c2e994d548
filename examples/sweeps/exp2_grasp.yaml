# Does a stiffer formation or a tighter trap-offset limit make exp2's particles turn with their
# hands? (docs/experiments.md, experiment 2: no.)
#   microhands sweep examples/sweeps/exp2_grasp.yaml --out grasp
base: exp2
vary:
  controller.formation_strength: [1.0e-3, 1.0e-2, 1.0e-1]
  controller.max_trap_offset_um: [1.25, 0.5]
seeds: 4
measures: [claims, success]
