# The default bench's run (`make run`), on the virtual rig: the world of wiring.yaml, the
# trail of maps/house.txt from the living room to the front door, the visitor walking in
# the corridor; the goal is the decision MCU's doorbell MOVE (5000, 3500, 45).
title: Living room to the front door (the default bench)
wiring: ../wiring.yaml
map: ../maps/house.txt
trail: [{polyline: "-4000,-1000 3500,-1000 3500,2500 5000,3500"}]
server: {sigma: 600, aperture: 380, scale: 150}
kinematic: {mode: trail, sync_step: 0.2}
goals: [[5000, 3500, 45]]
timeout: 150
short: true
expect:
  reached: true
  contacts: 0
