"""``python -m hydrobs.sweep SPEC.toml [options]``: the ``hydrobs sweep`` command."""

import sys

from .cli import main

if __name__ == "__main__":   # spawned workers import this module as __mp_main__
    sys.exit(main())
