"""`python -m chaoperform` runs the CLI."""

import sys

from chaoperform.cli import main

sys.exit(main())
