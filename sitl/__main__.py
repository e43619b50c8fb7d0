"""`python -m sitl`: the same as `guidance-sitl`."""

import sys

from sitl.cli import main

sys.exit(main())
