# box on the table, pivot (far bottom edge) 0.66 m in front of the robot base along +x,
# pushed along +x at the paper's height (objects.md). Load with tipdrake.station.LoadScenario;
# fields not given here take tipdrake.station.Scenario's defaults (see default.yaml).
# q0: finger horizontal along +x, ball 10 mm behind the pushed face
# (tipdrake.station.PushStartConfiguration).
object: box
object_pose: {x: 0.6138, y: 0.0, yaw: 0.0}
q0: [0.0, 0.547332, 0.775065, 0.0, -1.322296, 0.0]
