# Experiment 1 of the paper (Section 4, Fig. 12-13): two micro-hands carry two cornflour
# particles into a circle region while the stage follows a circle.
#
# Used as the paper gives them: k_q = 5e-4, L_k = 1e-5 I, beta = 4, chi = 2, R = 10.5 µm,
# s_x = s_y = 1, sigma = 1, K_s = 0.5 I, L_s = 1e-5 I4, 0.1 W per trap, 5 µm latex beads,
# particles about 8 µm across, FOV 47.95 x 36.11 µm, stage path
# z = (15.8 + 8.695 cos 0.4t, 24.3 + 8.695 sin 0.4t) µm.
#
# Chosen (the paper does not give them; see docs/experiments.md):
# - particles: circles of radius 4 µm; hands: 4 fingertips at 0/90/180/270° with bead centres
#   6.55 µm from the particle centre (a 0.05 µm gap); particles start at the left and right edges
#   of the FOV, 4 µm outside the region, so that their hands meet in it (Fig. 13(a)-(c));
# - region: centred in the FOV and carried with it (frame fov); the controller aims at a circle
#   0.5 µm smaller than R (radius_um: 10.0) because the beta-power potential only approaches
#   its boundary asymptotically; the claims are checked against R = 10.5 µm;
# - r = 3.25 µm is read as the surface gap between beads of different hands (centre distance
#   2a + r = 8.25 µm): centre distances below 5 µm are impossible for 5 µm beads, so the printed
#   value could never act;
# - L_k = 1.2e-7 I instead of the printed 1e-5 I: (36) adds (1/n) Gamma(x_r') phi to positions,
#   so phi carries seconds (1 + phi estimates 1/Omega = 0.0118 s). Read the printed gains in
#   time units where Omega = 1 (tau = 1/Omega): converting (37) to seconds multiplies L_k by
#   tau, 1e-5 x 0.0118 = 1.2e-7. A sweep over 1.2e-9 .. 1e-5 (docs/experiments.md) shows the
#   claims hold from 1.2e-9 to 1.2e-7 and break above (the printed 1e-5 flings the objects out);
# - region strength lambda = 1e-4 and a hand-speed cap of 1 µm/s (docs/controller.md) give the
#   paper's slow approach; collision strength 10 (stiff enough to hold the r gap within 0.1 µm); stage starts on its path, at z_d(0) with
#   velocity zd'(0); its nominal estimate is the rig's M = 0.1, B = 1.
# Units: µm, s, pN.
physics: {brownian: true}
rig:
  stage:
    initial_position_um: [24.495, 24.300]
    initial_velocity_um_s: [0.0, 3.478]
objects:
  - {shape: circle, radius_um: 4.0, position_um: [33.995, 42.600]}
  - {shape: circle, radius_um: 4.0, position_um: [62.895, 42.100]}
hands:
  - {object: 0, name: left}
  - {object: 1, name: right}
fingertips:
  - {position_um: [40.545, 42.600], hand: 0}   # 0°
  - {position_um: [33.995, 49.150], hand: 0}   # 90°
  - {position_um: [27.445, 42.600], hand: 0}   # 180°
  - {position_um: [33.995, 36.050], hand: 0}   # 270°
  - {position_um: [69.445, 42.100], hand: 1}   # 0°
  - {position_um: [62.895, 48.650], hand: 1}   # 90°
  - {position_um: [56.345, 42.100], hand: 1}   # 180°
  - {position_um: [62.895, 35.550], hand: 1}   # 270°
controller:
  kind: paper
  k_q: 5.0e-4
  L_k: [1.2e-7, 1.2e-7]
  chi: 2
  collision_distance_um: 8.25
  collision_beta: 4
  collision_strength: 10.0
  max_hand_speed_um_s: 1.0
  stage: {sigma_per_s: 1.0, K_s: [0.5, 0.5], L_s: [1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]}
  region:
    shape: {kind: circle, radius_um: 10.0}
    reference: {position_um: [23.975, 18.055], frame: fov}
    strengths: 1.0e-4
    beta: 4
  stage_trajectory: {kind: circle, centre_um: [15.8, 24.3], radius_um: 8.695, angular_rate_rad_s: 0.4}
timing:
  duration_s: 20.0
plant: contact
seed: 1
