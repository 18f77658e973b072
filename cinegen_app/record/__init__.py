"""Recording sessions: MCAP files (JSON or ROS 2), reading them back, CSV export, static publishing."""
