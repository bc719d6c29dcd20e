# Thesis Fig 7.10: an arbitrary curve: straights and 1.5 m arcs turning both ways.
base: robot.yaml
world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [-4000, -3100, 0]}}
programs:
  pheromone-server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, ../maps/arbitrary.txt, --sigma, "600", --aperture, "380", --scale, "150"]
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,-3100,0",
          --set, mode=trail, --set, sync_step=0.2]
experiment:
  title: Arbitrary curve
  figure: "7.10"
  trail:
    - {polyline: "-4600,-3100 -1500,-3100"}
    - {arc: "-1500,-1600,1500,-90,0"}
    - {arc: "1500,-1600,1500,180,90"}
    - {arc: "1500,1400,1500,-90,90"}
    - {polyline: "1500,2900 -2000,2900"}
    - {arc: "-2000,1400,1500,90,180"}
    - {polyline: "-3500,1400 -3500,-1100"}
  goals: [[-3500, -900, 270]]
  timeout: 150
  expect:
    reached: true
    rms_xte_mm: {max: 150}
    max_xte_mm: {max: 400}
    contacts: 0
