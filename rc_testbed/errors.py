"""The project's own error base: the command line turns these into one `rc-testbed CMD: error:` line."""

from __future__ import annotations


class RCTestbedError(Exception):
    """Base of every error a user can cause and fix (the message says how)."""


class TaskConfigError(RCTestbedError, TypeError, ValueError):
    """Unknown or ill-typed task keywords (a TypeError and a ValueError too, as Python raises for a bad keyword or value)."""


class ConfigError(RCTestbedError, ValueError):
    """Settings or inputs that cannot work together (too few episodes, a resume with other settings)."""


class ArgumentError(ConfigError):
    """A command-line value out of range, or a path that cannot be used; the message names the flag."""


class DeviceUnavailable(RCTestbedError, RuntimeError):
    """The requested compute device (e.g. CUDA) is not there."""
