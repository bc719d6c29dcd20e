# Thesis Fig 7.7: a straight trail, the robot starting 45° off it (v 300 mm/s, Δt 200 ms,
# σ 600 mm, b 380 mm, a 200 mm: thesis 7.4, L5160-5252).
base: robot.yaml
world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [-4000, 0, 45]}}
programs:
  pheromone-server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, ../maps/straight.txt, --sigma, "600", --aperture, "380", --scale, "150"]
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,0,45",
          --set, mode=trail, --set, sync_step=0.2]
experiment:
  title: Straight trail, 45° initial heading error
  figure: "7.7"
  trail: [{polyline: "-4600,0 4600,0"}]
  goals: [[4300, 0, 0]]
  timeout: 60
  band: 100
  short: true
  # Margins: the trail is 3 cells (600 mm) wide; staying within one cell of its centre line
  # once settled (RMS ≤ 100, max ≤ 200 mm) is what "follows the trail" means here.
  expect:
    reached: true
    settle_distance_mm: {max: 4000}
    rms_xte_mm: {max: 100}
    max_xte_mm: {max: 200}
    contacts: 0
