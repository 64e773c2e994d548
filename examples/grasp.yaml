# Four fingertips at 90° spacing cage a circular object (radius 4 µm) and hold still.
# Each bead centre is 4 + 2.5 + 0.05 = 6.55 µm from the object's centre (a 0.05 µm gap).
# Units: µm, s, pN; the stage starts at z = (0, 0), so the bodies sit inside the FOV.
physics:
  brownian: true
objects:
  - shape: circle
    radius_um: 4.0
    position_um: [24.0, 18.0]
hands:
  - {object: 0, name: cage}
fingertips:
  - {position_um: [30.55, 18.0], hand: 0}
  - {position_um: [24.0, 24.55], hand: 0}
  - {position_um: [17.45, 18.0], hand: 0}
  - {position_um: [24.0, 11.45], hand: 0}
controller:
  kind: hold
timing:
  duration_s: 2.0
plant: contact
seed: 1
output:
  path: grasp.nc
