"""A person at the wheel: drive a car of any track task in a window and record it (`rc-testbed teleop`).

controls (pure: inputs -> command, record button, requests), recorder (frames as the
data writer wants them), session (the simulator side), window (pygame: display,
keyboard, gamepad), loop (the 25 Hz tick), run (the command as a library call).
"""
