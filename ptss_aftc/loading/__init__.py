"""Loading tests without ROS: scenarios, metrics, rosbag2 bags (rosbags), analysis and
reports."""
