# Thesis Fig 7.9: an S curve (4-cell trail).
base: robot.yaml
world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [-4000, -2100, 0]}}
programs:
  pheromone-server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, ../maps/s_curve.txt, --sigma, "600", --aperture, "380", --scale, "150"]
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,-2100,0",
          --set, mode=trail, --set, sync_step=0.2]
experiment:
  title: S curve
  figure: "7.9"
  trail:
    - {polyline: "-4600,-2100 -4000,-2100"}
    - {s_curve: "-4000,-2100,8000,4000,0"}
    - {polyline: "4000,1900 4600,1900"}
  goals: [[4300, 1900, 0]]
  timeout: 90
  expect:
    reached: true
    rms_xte_mm: {max: 150}
    max_xte_mm: {max: 350}
    contacts: 0
