"""Closed-loop tools on the ROS-free batch runner: studies, rates, acceptance."""
