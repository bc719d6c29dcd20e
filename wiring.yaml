# The default bench (`make run`). It grows as emulators land.
#
#   base:    the Pioneer 3-DX emulator (ARCOS SIP); point an ARCOS client or the kinematic
#            MCU at run/ports/base.mcu (9600 8N1), e.g. ARIA's -rp run/ports/base.mcu
#   radio:   the 9600-baud pheromone radio channel, a shared medium (DLE frames): the
#            pheromone server answers queries; run/ports/radio.robot is the robot MCU's
#            modem, run/ports/radio.ground a ground station's
#   console: an in-process echo emulator; talk to it on run/ports/console.user, e.g.
#            python -m serial.tools.miniterm run/ports/console.user 9600
#   loop:    a supervised echo program on end a; end b is yours (run/ports/loop.b).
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
      ground: {kind: pty}
  console:
    baud: 9600
    ends:
      emu: {kind: internal}
      user: {kind: pty}
  loop:
    baud: 9600
    ends:
      a: {kind: pty}
      b: {kind: pty}

emulators:
  pioneer:
    kind: pioneer_sip
    port: base.robot
    options: {subclass: p3dx-sh}
  echo:
    kind: echo
    port: console.emu
    options: {upper: true}

programs:
  pheromone-server:
    # maps/straight.txt's trail is 3 cells of peak 100: its centre line reads ~27500,
    # so scale 150 puts it near 183 and keeps the gradient across the trail unsaturated
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, maps/straight.txt, --scale, "150"]
    restart: on-failure
  loop-echo:
    cmd: [python, -m, tests.programs.echo, --port, "{ports.loop.a}"]
    restart: on-failure
    backoff: {initial: 0.5, max: 10}

# The shared world: a 10 x 10 m room with a table-sized obstacle, one person walking.
world:
  room: {width: 10000, height: 10000}
  obstacles:
    - [[1500, -400], [2300, -400], [2300, 400], [1500, 400]]
  people:
    - {name: visitor, waypoints: [[-3000, 3000], [3000, 3000]], speed: 800, loop: true}
  robots:
    robot: {body: p3dx, pose: [0, 0, 0]}
