import sys

from rc_testbed.cli import main

sys.exit(main())
