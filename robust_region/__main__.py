"""``python -m robust_region``: the ``robust-region`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
