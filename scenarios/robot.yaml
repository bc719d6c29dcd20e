# The base wiring of the thesis experiments (docs/experiments.md): the robot side of the
# PRA, every scenarios/*.yaml names it with `base: robot.yaml` and adds its world, the
# programs' arguments and its experiment: section. Runs on the panel in virtual time
# (`prabench scenario NAME`; `prabench up scenarios/NAME.yaml --virtual` runs the same
# wiring without the ground station's goals).
#
#   base:   Pioneer 3-DX emulator (ARCOS SIP) <-> kinematic MCU (9600 8N1)
#   radio:  the shared 9600-baud radio (DLE frames): pheromone server, kinematic MCU, and
#           the ground station's end, which sends the experiment's goals (DefineTarget)
#
# Not a scenario itself: it has no experiment: section (`prabench scenario` skips it).
bench:
  seed: 1

wires:
  base:
    baud: 9600
    protocol: arcos
    ends:
      robot: {kind: internal}
      mcu: {kind: pty}
  radio:
    baud: 9600
    medium: true
    protocol: radio
    ends:
      server: {kind: pty}
      robot: {kind: pty}
      ground: {kind: pty}

emulators:
  pioneer: {kind: pioneer_sip, port: base.robot}

programs:
  # a scenario gives the map and the parameters (lists are replaced, not merged); a
  # goal-mode scenario removes it with `pheromone-server: null`
  pheromone-server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, ../maps/straight.txt]
  # a scenario gives --start (the robot's pose in its world) and its --set KEY=VALUE
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1"]

world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [0, 0, 0]}}
