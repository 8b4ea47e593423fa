"""pytest fixtures for node tests (filled in by the ROS 2 layer work)."""
