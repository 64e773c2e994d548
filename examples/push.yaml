# One fingertip pushes an untrappable circular object (radius 4 µm) to the right.
# Units: µm, s, pN (see microhands.units). Omitted fields take the documented defaults
# (water at 25 °C, 5 µm latex beads, 0.1 W traps at 200 pN/µm per W, 210 frames/s).
# The FOV frame's origin is the FOV's corner; the stage starts at z = (0, 0), so stage-frame
# positions below lie inside the 47.95 µm × 36.11 µm field of view.
physics:
  brownian: true
objects:
  - shape: circle
    radius_um: 4.0
    position_um: [24.0, 18.0]
hands:
  - {object: 0, name: pusher}
fingertips:
  # bead radius 2.5 µm, 0.05 µm gap to the object: x = 24 - 4 - 2.5 - 0.05
  - {position_um: [17.45, 18.0], hand: 0}
controller:
  kind: open_loop
  trap_velocity_um_s: [2.0, 0.0]   # one [vx, vy] for every fingertip
  stage_input_pN: [0.0, 0.0]
timing:
  duration_s: 3.0
  control_rate_Hz: 210
plant: contact
seed: 1
output:
  path: push.nc   # relative to the working directory; `--out` overrides it
