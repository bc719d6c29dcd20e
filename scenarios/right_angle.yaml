# Thesis Fig 7.8: a trail with a right-angle left turn.
title: Right-angle turn
figure: "7.8"
map: ../maps/right_angle.txt
trail: [{polyline: "-4600,-2000 2000,-2000 2000,4400"}]
server: {sigma: 600, aperture: 380, scale: 150}
world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [-4000, -2000, 0]}}
kinematic: {mode: trail, sync_step: 0.2}
goals: [[2000, 4100, 90]]
timeout: 90
short: true
# The corner is where the error peaks: the robot cuts it by up to about half a trail width.
expect:
  reached: true
  rms_xte_mm: {max: 150}
  max_xte_mm: {max: 450}
  contacts: 0
