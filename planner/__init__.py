"""Grasp affordances (objects, palm poses, campaigns, grasp database, indices, reports) and
arm motion (Pinocchio inverse kinematics, ruckig trajectories)."""
