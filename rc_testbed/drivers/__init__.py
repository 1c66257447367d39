"""Scripted expert drivers: lane keeping, overtaking, leaders, recovery injection, DART, DAgger."""
