"""PyBullet digital twin: the SoftHand with its adaptive synergy, the arm, scenes, grasp trials."""
