"""``python -m companion``: the companion package's own CLI, :func:`companion.cli.main` (the
options of ``hexftc companion``)."""

import sys

from companion.cli import main

if __name__ == "__main__":
    sys.exit(main())
