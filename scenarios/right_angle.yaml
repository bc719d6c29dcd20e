# Thesis Fig 7.8: a trail with a right-angle left turn.
base: robot.yaml
world:
  room: {width: 10000, height: 10000}
  robots: {robot: {body: p3dx, pose: [-4000, -2000, 0]}}
programs:
  pheromone-server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}",
          --map, ../maps/right_angle.txt, --sigma, "600", --aperture, "380", --scale, "150"]
  kinematic:
    cmd: [python, -m, mcu.kinematic, --pioneer, "{ports.base.mcu}",
          --radio, "{ports.radio.robot}", --rid, "1", "--start=-4000,-2000,0",
          --set, mode=trail, --set, sync_step=0.2]
experiment:
  title: Right-angle turn
  figure: "7.8"
  trail: [{polyline: "-4600,-2000 2000,-2000 2000,4400"}]
  goals: [[2000, 4100, 90]]
  timeout: 90
  short: true
  # The corner is where the error peaks: the robot cuts it by up to about half a trail width.
  expect:
    reached: true
    rms_xte_mm: {max: 150}
    max_xte_mm: {max: 450}
    contacts: 0
