"""Lab tools on recorded loading tests: actuator identification, torque-loop bandwidth,
the AFTC's loop-gain box."""
