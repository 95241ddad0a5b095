# The paper's line layout (three RPLIDARs on one side of a 20 m walkway), matching
# the simulator preset lidar_driver.sim.scene.preset("line", ...).
# Started by: gait_graph config/line.yaml [--source sim|emulator|serial|replay:<rec>] [--calib]
# extrinsics.<s> = [x, y, yaw] of sensor s in the reference frame (lidar1),
# computed from the preset's sensor poses; replace them with your calibration.
/**:
  ros__parameters:
    sensors: [lidar1, lidar2, lidar3]
    reference_sensor: lidar1
    leg_radius: 0.055
    cylinder_radius: 0.10          # the simulator's calibration cylinder (sim_scene.CYLINDER_RADIUS)
    range_noise_per_m: 0.001
    angle_noise_deg: 0.001
    # walkway in the lidar1 frame (lidar1 at world (10, -1) facing +y): the simulated
    # walks run along world y=0 from x=0 to at most 20.81, i.e. lidar1-frame x=1.0, y from 10 to -10.81
    # (the shins overshoot the 20 m; test/test_e2e_configs.py checks every preset walk stays inside)
    walkway: [0.4, 10.5, 1.6, 10.5, 1.6, -11.3, 0.4, -11.3]
    extrinsics:
      lidar1: [0.0, 0.0, 0.0]
      lidar2: [0.0, 6.7, -0.370796]
      lidar3: [0.0, -6.7, 0.329204]

sim_lidar:
  ros__parameters:
    layout: line
    kind: walk
    speed: normal
    seed: 0
    # one walk, then the person stands still (sim_lidar keeps running; the fusion flushes after
    # idle_flush). loop: true replays the walk endlessly, but the walker jumps back to the start
    # between passes and the fusion reports that jump as one long step.
    loop: false

# per-sensor drivers (--source serial); serial ports are the lab's. With --source emulator
# gait_graph gives each driver its emulator's pty, and each emulator the scene of the
# sim_lidar section above (layout, kind, speed, seed) as seen by that sensor
lidar1_driver:
  ros__parameters:
    serial_port: /dev/ttyUSB0
lidar2_driver:
  ros__parameters:
    serial_port: /dev/ttyUSB1
lidar3_driver:
  ros__parameters:
    serial_port: /dev/ttyUSB2

# detectors (node <s>_legs, parameter sensor set by gait_graph) and fusion:
# their own parameters keep the packages' defaults unless set here
lidar1_legs:
  ros__parameters:
    sensor: lidar1
lidar2_legs:
  ros__parameters:
    sensor: lidar2
lidar3_legs:
  ros__parameters:
    sensor: lidar3
# gait_fusion and multi_calib: package defaults (add a section here to override)
