"""KUKA LWR4+ over FRI 1.x: wire format, remote-side control loop, simulated controller.

Never imports PyBullet: the twin plugs into the simulated controller's plant interface.
"""
