# Thesis Fig 7.12: a 3 m corridor with boxes along both walls and one in the middle, and two
# people: one walking the other way along the wall, one crossing (0.3 m/s: "practically no missed
# obstacles", L5254-5305).
base: robot.yaml
world:
  room: {width: 16000, height: 3000}
  obstacles:
    - [[-4000, 500], [-3400, 500], [-3400, 1500], [-4000, 1500]]
    - [[-1000, -1500], [-400, -1500], [-400, -400], [-1000, -400]]
    - [[1500, -300], [2100, -300], [2100, 300], [1500, 300]]
  people:
    - {name: walker, waypoints: [[7500, 900], [-7500, 900]], speed: 400}
    - {name: crosser, waypoints: [[5000, 1400], [5000, -1400]], speed: 300, loop: true}
  robots: {robot: {body: p3dx, pose: [-7000, 0, 0]}}
programs:
  pheromone-server: null   # goal mode: no pheromone queries
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-7000,0,0",
          --set, mode=goal, --set, sync_step=0.2]
experiment:
  title: Corridor with obstacles and people
  figure: "7.12"
  goals: [[7000, 0, 0]]
  timeout: 180
  notes: >-
    The world's people walk their waypoints blindly: a person who walks into a robot that has
    stopped for them counts as a contact, which is why one is allowed here.
  expect:
    reached: true
    contacts: {max: 1}
