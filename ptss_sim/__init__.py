"""ptss_sim: the electric load simulator plant and the actuator it is bolted to (ROS-free core)."""
