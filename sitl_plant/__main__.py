"""``python -m sitl_plant`` is ``hexftc plant`` (same options, same error handling)."""

import sys

from hexftc.cli import main

if __name__ == "__main__":
    sys.exit(main(["plant", *sys.argv[1:]]))
