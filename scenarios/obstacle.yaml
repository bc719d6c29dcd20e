# Thesis Fig 7.11: go to a goal with one obstacle on the straight line to it (bubble
# rebound, 6.3).
base: robot.yaml
world:
  room: {width: 10000, height: 10000}
  obstacles:
    - [[-500, -400], [300, -400], [300, 400], [-500, 400]]
  robots: {robot: {body: p3dx, pose: [-3000, 0, 0]}}
programs:
  pheromone-server: null   # goal mode: no pheromone queries
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-3000,0,0",
          --set, mode=goal, --set, sync_step=0.2]
experiment:
  title: Single obstacle
  figure: "7.11"
  goals: [[3000, 0, 0]]
  timeout: 60
  short: true
  # Margins: no contact and no stall is the thesis's criterion (a missed obstacle); 50 mm of
  # clearance (the run gives ~160) keeps a sonar-noise change from passing silently.
  expect:
    reached: true
    contacts: 0
    stalls: 0
    obstacles: {min: 1}
    clearance_mm: {min: 50}
