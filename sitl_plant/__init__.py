"""sitl_plant — the simulated hexarotor: truth physics, motors, faults, wind, sensors,
its PX4-like autopilot, and the MAVLink surface that MAVSDK, GCSs and the companion talk to."""
