# Thesis Fig 7.13 / 6.12: bubble rebound cannot leave a U-shaped trap on its own; the
# ground station gives intermediate goals around it.
base: robot.yaml
world:
  room: {width: 12000, height: 10000}
  walls:
    - [-1000, -2000, 1500, -2000]
    - [1500, -2000, 1500, 2000]
    - [1500, 2000, -1000, 2000]
    - [-3500, 3000, -3500, 5000]
    - [3500, -5000, 3500, -3000]
  robots: {robot: {body: p3dx, pose: [-4000, 0, 0]}}
programs:
  pheromone-server: null   # goal mode: no pheromone queries
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,0,0",
          --set, mode=goal, --set, sync_step=0.2]
experiment:
  title: Intermediate goals through a maze
  figure: "7.13"
  goals: [[-2000, 3200, 0], [3000, 3200, 0], [4500, 0, 0]]
  timeout: 180
  expect:
    reached: true
    goals_reached: 3
    contacts: 0
