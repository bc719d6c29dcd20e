# The default bench (`make run`): the whole PRA of the thesis (Fig 7.3-7.5) in one flat.
#
#   base:   Pioneer 3-DX emulator (ARCOS SIP) <-> kinematic MCU (run/ports/base.mcu, 9600 8N1)
#   radio:  the shared 9600-baud radio (DLE frames): pheromone server, kinematic MCU,
#           decision MCU, and a ground station end for you (run/ports/radio.ground):
#           `prabench target 5000 3500 45`, `prabench robot stop`
#   bus:    MODBUS RTU I/O modules (dio16 id 1, ai8 id 2) <-> decision MCU (run/ports/bus.plc)
#   voice:  voice PC -> protocol converter (a spoken STOP is io1.di5)
#
# The run: the doorbell rings at 2 s (scenario); nobody moves in the rooms (the motion
# detectors I1-I3 stay 0), so 15 s later the decision MCU's Fig 4.5 program sends
# MOVE 5000,3500,45; the kinematic MCU follows the pheromone trail from the living room to
# the front door, past the visitor walking in the corridor and the plant. The bench ends
# when the robot is at the door (goal:), prints a summary and writes run/trajectory.png.
# `prabench up --forever` keeps it up.
bench:
  seed: 1
  grace: 3.0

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
      decision: {kind: pty}
      ground: {kind: pty}
  bus:
    baud: 9600
    protocol: modbus
    ends:
      io: {kind: internal}
      plc: {kind: pty}
  voice:
    baud: 9600
    ends:
      pc: {kind: internal}
      converter: {kind: internal}

emulators:
  pioneer:
    kind: pioneer_sip
    port: base.robot
    options: {subclass: p3dx-sh}
  io:
    kind: modbus_io
    port: bus.io
    options: {modules: {1: {model: dio16, di: {5: voice.STOP}}, 2: {model: ai8}}}
  voice-pc: {kind: voice, port: voice.pc}
  voice-gateway:
    kind: voice_converter
    port: voice.converter
    options: {commands: [STOP, GO]}

programs:
  pheromone-server:
    # maps/house.txt's trail is 3 cells of peak 100: scale 150 puts its centre line near
    # 183 and keeps the gradient across it unsaturated (docs/pheromone_server.md)
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, maps/house.txt, --sigma, "600", --scale, "150"]
    restart: on-failure
  decision:
    cmd: [python, -m, mcu.decision, --program, mcu/rdpl/examples/doorbell.src,
          --modbus, "{ports.bus.plc}", --radio, "{ports.radio.decision}", --rid, "1",
          --report, "10"]
    restart: on-failure
  kinematic:
    # odometry starts where the robot stands: --start is that pose on the map
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,-1000,0"]
    restart: on-failure

# The flat: living room (x < 0), a doorway at (0, -1000), a corridor east to the hall, the
# front door at the top right; kitchen above the corridor, bedroom below it.
world:
  room: {width: 12000, height: 10000}
  walls:
    - [0, -5000, 0, -1600]
    - [0, -400, 0, 5000]
    - [0, -2500, 6000, -2500]
    - [0, 500, 2500, 500]
    - [2500, 1500, 2500, 5000]
  obstacles:
    - [[-5500, 1000], [-3500, 1000], [-3500, 2000], [-5500, 2000]]      # sofa
    - [[-2500, -3500], [-1500, -3500], [-1500, -2700], [-2500, -2700]]  # table
    - [[4800, -2400], [5900, -2400], [5900, -1500], [4800, -1500]]      # cabinet
    - [[4600, 600], [5000, 600], [5000, 1000], [4600, 1000]]            # plant
  people:
    - {name: visitor, waypoints: [[3000, -400], [600, -400]], speed: 400, loop: true}
  sensors:
    - {name: io1.di1, kind: motion, area: [[-6000, -5000], [0, -5000], [0, 5000], [-6000, 5000]]}
    - {name: io1.di2, kind: motion, area: [[0, 500], [2500, 500], [2500, 5000], [0, 5000]]}
    - {name: io1.di3, kind: motion, area: [[0, -5000], [6000, -5000], [6000, -2500], [0, -2500]]}
  robots:
    robot: {body: p3dx, pose: [-4000, -1000, 0]}

scenario:
  - {at: 2.0, set: io1.di0, value: 1, for: 0.3}   # the doorbell (I0)

goal:
  robot: robot
  at: [5000, 3500]
  within: 400
  timeout: 150
  radio: radio
  map: maps/house.txt
  trail: [{polyline: "-4000,-1000 3500,-1000 3500,2500 5000,3500"}]
