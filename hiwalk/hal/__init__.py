"""Hardware abstraction layer: CAN wire protocol, IMU frames and drivers for the Hi robot."""
