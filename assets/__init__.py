"""Data package: the car's MJCF models and the shipped policy (installed as rc_testbed.assets)."""
