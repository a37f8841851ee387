"""Loading tests without ROS: scenarios, metrics, rosbag2 bags (rosbags), analysis,
figures and reports."""
