# Every Scenario field with its default (tipdrake.station.Scenario), for reference.
# LoadScenario(filename=...) fills any field a file omits from these defaults. SI units,
# angles in rad. Optional fields, absent here because their default is automatic:
#   object_pose: {x, y, yaw}  default: pivot `pivot_distance` in front of the base
#   q0: [6 joint angles]      default: the push-start IK pose (tipdrake.station)
#   push_height: m above the table, default: the object's recommended one
#   camera.X_WC: a Transform, default: looking along the pivot axis at the tag
#   fingertip_mesh_resolution: m, default: the tool model's 4 mm (converged; coarser runs
#                             faster and less true: models/irb120/tool.sdf)
# Friction values are the effective pair coefficients (object-table, finger-object).
# Drake's spellings load to the same fields: `directives:` for the arm, tool, table and
# object (models/scenarios/box.yaml), `model_drivers:` for the rig's links
# (docs/hardware.md §4) and `cameras: {camera0: CameraConfig}` for the camera.
object: box
pivot_distance: 0.66
push_yaw: 0.0
robot_base:
  translation: [0.0, 0.0, 0.035]
  rotation: {}
table_top_z: 0.0
table_center:
  x: 0.4
  y: 0.0
  yaw: 0.0
table_friction: 0.6
fingertip_friction: 0.4
plant:
  time_step: 0.001
  use_sampled_output_ports: true
  penetration_allowance: 0.001
  stiction_tolerance: 0.0001
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: sap
  sap_near_rigid_threshold: 0.3
  contact_surface_representation: polygon
  adjacent_bodies_collision_filters: true
ft_sensor:
  rate_hz: 500.0
  noise:
    force_sd: 0.03
    torque_sd: 0.001
    bias: 0.05
    torque_bias: 0.002
    drift: 0.002
    drift_wander: 0.002
  seed: 0
camera:
  enabled: false
  width: 640
  height: 480
  fov_y: 0.47108996144172666
  rate_hz: 30.0
  distance: 0.6
  # "process": rendered in a worker process, in parallel with the simulation; "inline": on
  # the simulation's thread. Both give the same images at the same times.
  renderer: process
  # output_delay (s, absent: 0.9 / rate_hz): latency from a frame's capture to its output;
  # camera0.image_time gives the capture time. The inline renderer also accepts 0.
# Drake's VisualizationConfig, applied when the station gets a Meshcat (simulate --meshcat,
# and the replay that --out writes): the illustration alone, as a replay should show it.
visualization:
  publish_period: 0.015625
  publish_illustration: true
  publish_proximity: false
  publish_contacts: false
  publish_inertia: false
# The rig's section (hardware:) is in models/scenarios/hardware.yaml.
