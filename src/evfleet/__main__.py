"""`python -m evfleet` runs the command line."""

import sys

from evfleet.cli import main

sys.exit(main())
