# `tipdrake run --scenario models/scenarios/hardware.yaml`: one push-retract trial on the
# real arm. These are LOOPBACK defaults for a dry run against the emulators on this PC:
#   tipdrake egm-sim --plant drake --scenario models/scenarios/box.yaml \
#       --netft-port 49152 --tilt-port 6600
# For the real rig put the PC's address on the robot network under hardware.egm, the
# sensor's under hardware.netft (and its counts per unit), and the vision process's stream
# (or a camera) under hardware.tilt; docs/hardware.md explains each field.
# The same schema as a simulation scenario (tipdrake.station.Scenario), loaded with
# tipdrake.hardware.run.LoadHardwareScenario; fields left out keep their defaults.
# SI units, angles in rad.

# The scene, as in simulation: the robot base, the object (catalogue name or SDF) and its
# pose on the table give the pivot line and the planar CoM (known: the method assumes it);
# push height, q0 (the push start pose; the measured joints must be within
# hardware.q0_tolerance of it) and the friction estimates (for the tip-before-slide
# check). The same values as models/scenarios/box.yaml, so the emulated rig and this file
# describe one setup.
object: box
object_pose: {x: 0.6138, y: 0.0, yaw: 0.0}
robot_base:
  translation: [0.0, 0.0, 0.035]
table_top_z: 0.0
q0: [0.0, 0.547332, 0.775065, 0.0, -1.322296, 0.0]
table_friction: 0.6
fingertip_friction: 0.4

# The rig (tipdrake.hardware.config.HardwareConfig).
hardware:
  egm:
    address: 127.0.0.1        # this PC's address on the robot network
    port: 6510                # the UDPUC device's remote port
    comm_timeout_s: 0.1
    first_message_timeout_s: 5.0
    max_step_rad: 0.004
  netft:
    address: 127.0.0.1        # the sensor (ATI's factory default: 192.168.1.1)
    port: 49152
    calibration:
      counts_per_force: 1000000.0
      counts_per_torque: 1000000.0
  egm_period_s: 0.004
  ft_period_s: 0.002
  stop_on_egm_fault: true
  # The tilt: !UdpTiltConfig (a vision / motion-capture process, or egm-sim --tilt-port,
  # sending tipdrake-tilt/1 datagrams to this PC) or !CameraTiltConfig (a camera on this
  # PC: source, calibration yaml, X_WC, rate_hz, tag_id, tag_size).
  tilt: !UdpTiltConfig
    address: 127.0.0.1
    port: 6600
    first_frame_timeout_s: 2.0
    fresh_s: 0.1
  eta: 0.1
  controller: mpc
  q0_tolerance: 0.017453292519943295   # 1 deg
  ft_stale_s: 0.1
  max_trial_s: 120.0
  time_scale: 1.0
  # truth: {mass: 0.658, z_c: 0.14624}   # only if measured some other way: adds rel_error
  # tool_mass: 0.321   # kg beyond the F/T's measuring point; default the tool model's
