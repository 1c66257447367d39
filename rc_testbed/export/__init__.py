"""Datasets out to the tools people already use: LeRobot v3 and DonkeyCar tub v2.

Each format is one module; it reads a dataset through `rc_testbed.data` and writes
another tool's layout. Nothing in the data layer imports from here.
"""
