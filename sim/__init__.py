"""The simulator: MuJoCo pouring scene (``sim.scene``) and echo synthesizers (``sim.echo``).

Depends on ``radareye`` only for the RadarConfig and frame contract.
"""
