"""companion — the companion computer: EKF state estimation, motor-failure detection and
isolation, reconfigured operating points and feedback control, actuator override over MAVLink.
It never imports sitl_plant: it knows the vehicle only through MAVLink and the airframe file."""
