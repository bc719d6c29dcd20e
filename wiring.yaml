# The default bench (`make run`). It grows as emulators land.
#
#   console: an in-process echo emulator; talk to it on run/ports/console.user, e.g.
#            python -m serial.tools.miniterm run/ports/console.user 9600
#   loop:    a supervised echo program on end a; end b is yours (run/ports/loop.b).
bench:
  seed: 1
  grace: 3.0

wires:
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
  echo:
    kind: echo
    port: console.emu
    options: {upper: true}

programs:
  loop-echo:
    cmd: [python, -m, tests.programs.echo, --port, "{ports.loop.a}"]
    restart: on-failure
    backoff: {initial: 0.5, max: 10}

world: {}
