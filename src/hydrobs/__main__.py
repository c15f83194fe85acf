"""``python -m hydrobs``: the same as the ``hydrobs`` command."""

import sys

from .cli import main

sys.exit(main())
