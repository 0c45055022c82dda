# box on the table, pivot (far bottom edge) 0.66 m in front of the robot base along +x,
# pushed along +x at the paper's height (objects.md). Load with tipdrake.station.LoadScenario;
# fields not given here take tipdrake.station.Scenario's defaults (see default.yaml).
#
# The scene is spelled as Drake model directives, as the other scenarios spell it with the
# named fields robot_base, table_center, table_top_z, object and object_pose: either form
# loads to the same scenario (tipdrake.station.directives). The arm and tool are the
# station's own models, the tool welded to the flange as below. The object is a free body;
# its pose is its body's, turned about z only, and its height is the table's (the station
# sets it resting on the table).
directives:
- add_model:
    name: irb120
    file: package://tipdrake_models/irb120/irb120.sdf
- add_weld:
    parent: world
    child: irb120::base
    X_PC:
      translation: [0.0, 0.0, 0.035]
- add_model:
    name: tool
    file: package://tipdrake_models/irb120/tool.sdf
- add_weld:
    parent: irb120::link_6
    child: tool::ft_sensor
    X_PC:
      rotation: !Rpy {deg: [0.0, 90.0, 0.0]}
- add_model:
    name: table
    file: package://tipdrake_models/objects/table.sdf
- add_weld:
    parent: world
    child: table::table
    X_PC:
      translation: [0.4, 0.0, 0.0]
- add_model:
    name: object
    file: package://tipdrake_models/objects/box.sdf
    default_free_body_pose:
      box:
        translation: [0.6138, 0.0, 0.0]
# q0: finger horizontal along +x, ball 10 mm behind the pushed face
# (tipdrake.station.PushStartConfiguration).
q0: [0.0, 0.547332, 0.775065, 0.0, -1.322296, 0.0]
