# Two micro-hands, each of four fingertips caging a circular object (radius 4 µm), are driven by
# the paper's controller into one circle region (radius 10.5 µm) attached to the field of view.
# Each bead centre is 4 + 2.5 + 0.05 = 6.55 µm from its object's centre, at 0°, 90°, 180°, 270°.
# The region's centre is 24, 18 µm from the FOV origin; the stage holds at z = (0, 0), so stage
# and FOV frames coincide. Region strength λ = 1e-4: the region error grows like distance⁷ with
# β = 4 (docs/model.md §3), so far from the region the feedback is capped at max_hand_speed_um_s (20 µm/s)
# and within 1 µm of it the hands move at a few µm/s. Every other constant of the
# controller takes its documented default; the nominal Ω of each hand is computed from the
# physics. Rigid-grasp plant without Brownian motion. Units: µm, s, pN.
physics:
  brownian: false
objects:
  - {shape: circle, radius_um: 4.0, position_um: [12.0, 12.0]}
  - {shape: circle, radius_um: 4.0, position_um: [36.0, 24.0]}
hands:
  - {object: 0, name: left}
  - {object: 1, name: right}
fingertips:
  - {position_um: [18.55, 12.0], hand: 0}
  - {position_um: [12.0, 18.55], hand: 0}
  - {position_um: [5.45, 12.0], hand: 0}
  - {position_um: [12.0, 5.45], hand: 0}
  - {position_um: [42.55, 24.0], hand: 1}
  - {position_um: [36.0, 30.55], hand: 1}
  - {position_um: [29.45, 24.0], hand: 1}
  - {position_um: [36.0, 17.45], hand: 1}
controller:
  kind: paper
  region:   # one region for both hands
    shape: {kind: circle, radius_um: 10.5}
    reference: {position_um: [24.0, 18.0], frame: fov}
    strengths: 1.0e-4
    beta: 4
  stage_trajectory: {kind: hold, position_um: [0.0, 0.0]}
timing:
  duration_s: 20.0
plant: rigid
seed: 1
output:
  path: two_hands_circle.nc
