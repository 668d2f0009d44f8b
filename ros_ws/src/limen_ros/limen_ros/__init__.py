"""ROS 2 wiring for LIMEN. The nodes are thin: protocol, bags and φ live in ``limen``."""
