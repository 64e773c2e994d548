# A micro-hand of four fingertips cages an elongated grain (an ellipse, 10 µm × 6 µm) and
# carries it across the field of view while the stage drifts under a constant drive.
# Open loop: every trap moves at 2 µm/s along x and 1 µm/s along y (FOV frame); the stage is
# driven with u = (0.3, 0) pN, so with B = 1 pN·s/µm it settles at 0.3 µm/s within M/B = 0.1 s.
# Units: µm, s, pN. The stage starts at z = (0, 0), so stage and FOV frames coincide at t = 0.
physics:
  brownian: true
objects:
  - shape: ellipse
    semi_axes_um: [5.0, 3.0]
    position_um: [16.0, 14.0]
    angle_rad: 0.0
hands:
  - {object: 0, name: carrier}
fingertips:   # 0.05 µm off the grain's surface, at parametric angles 0°, 90°, 180°, 270°
  - {position_um: [23.55, 14.0], hand: 0}
  - {position_um: [16.0, 19.55], hand: 0}
  - {position_um: [8.45, 14.0], hand: 0}
  - {position_um: [16.0, 8.45], hand: 0}
controller:
  kind: open_loop
  trap_velocity_um_s: [2.0, 1.0]
  stage_input_pN: [0.3, 0.0]
timing:
  duration_s: 6.0
plant: contact
seed: 2026
output:
  path: results/carry.nc
