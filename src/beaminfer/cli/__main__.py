"""``python -m beaminfer.cli``: the command line."""

import sys

from beaminfer.cli import main

sys.exit(main())
