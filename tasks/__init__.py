"""Data package: the scenario tables of the task suite (installed as rc_testbed.tasks)."""
