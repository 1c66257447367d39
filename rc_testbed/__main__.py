import sys

from rc_testbed.cli import run

sys.exit(run())
