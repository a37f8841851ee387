"""The parameter tables of the nodes, declarative and ROS-free: spec, checks, YAML and
Markdown generation, and the controller node's table."""
