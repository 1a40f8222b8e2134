"""``python -m mistviz``: see :mod:`mistviz.cli`."""

import sys

from .cli import main

sys.exit(main())
