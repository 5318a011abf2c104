"""What a real-time loop of this project does once it is set up, before it starts.

CPython's cyclic garbage collector scans every tracked object in a full (generation 2)
collection. After the imports and set-up of the plant or the companion (numpy, scipy,
numba, pymavlink, filterpy, the pre-computed plans) that is ~150,000 objects: a full
collection took 0.1–0.5 s on the 2-core development VM, and one falls due every few
seconds of a 250 Hz loop. A companion stopped that long misses ``COM_OVR_LOSS_T`` (0.1 s)
and the plant takes the motors back (issue 10). :func:`settle` runs one collection and
freezes what survives (``gc.freeze``, as the Python docs advise for long-running servers),
so later collections only look at objects made since.
"""

from __future__ import annotations

import gc

__all__ = ["settle"]


def settle() -> int:
    """Collect once and move every surviving object out of the collector's reach.

    Returns the number of objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
