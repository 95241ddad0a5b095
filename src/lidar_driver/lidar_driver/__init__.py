"""RPLIDAR serial driver (protocol core, emulator) and a ground-truth multi-LiDAR simulator, replay and record tools; all publish sensor_msgs/LaserScan in one convention."""
