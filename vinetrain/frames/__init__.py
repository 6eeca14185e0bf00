"""Frames from recordings: videos (video.py) and ROS / RealSense bags (bags.py, which reads with bag_reader.py,
pairs colour with depth with pairing.py and decodes sensor_msgs images with messages.py)."""
