"""The SoftHand application: command line, configuration loading, grasp execution.

Kept import-light: the command line imports heavy engines (PyBullet, Pinocchio) only inside
the commands that need them.
"""

__version__ = "0.1.0"
