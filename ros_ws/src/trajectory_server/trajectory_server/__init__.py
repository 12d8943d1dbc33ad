"""Serves the repeating reference trajectory, latched, as trajectory_msgs/JointTrajectory."""
