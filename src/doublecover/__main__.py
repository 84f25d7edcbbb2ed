"""``python -m doublecover`` is the ``doublecover`` console script."""

import sys

from doublecover.cli import main

sys.exit(main())
