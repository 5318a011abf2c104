"""``python -m sitl_plant`` is ``hexftc plant`` (same options, same error handling): the plant
package's own CLI, :func:`sitl_plant.link.cli.main` (``hexftc sim`` has no ``python -m``)."""

import sys

from sitl_plant.link.cli import main

if __name__ == "__main__":
    sys.exit(main())
