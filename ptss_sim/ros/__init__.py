"""The ROS side of the simulator: the simulator node, the whole graph in one process in
lockstep, and the commands that drive it (demo, bandwidth, graph evidence)."""
