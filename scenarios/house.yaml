# The default bench's run (`make run`), on the panel in virtual time: wiring.yaml itself
# as the base (its world, wires, emulators and pheromone server: the trail of
# maps/house.txt from the living room to the front door, the visitor walking in the
# corridor), without its decision MCU and its doorbell: the ground station sends the
# decision MCU's doorbell MOVE (5000, 3500, 45) itself.
base: ../wiring.yaml
scenario: []
goal: null
programs:
  decision: null
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,-1000,0",
          --set, mode=trail, --set, sync_step=0.2]
experiment:
  title: Living room to the front door (the default bench)
  trail: [{polyline: "-4000,-1000 3500,-1000 3500,2500 5000,3500"}]
  goals: [[5000, 3500, 45]]
  timeout: 150
  short: true
  expect:
    reached: true
    contacts: 0
