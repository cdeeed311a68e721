"""SoftHand board: qbrobotics serial protocol, serial and CAN transports, client, emulator.

Never imports PyBullet: the twin plugs into this package's plant interface from ``sim_twin``.
"""
