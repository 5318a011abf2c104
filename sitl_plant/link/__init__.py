"""The plant's MAVLink surface: UDP links, wire codec, signing guard, pacing, tlog.

Everything here is I/O around :class:`sitl_plant.vehicle.Vehicle`, which owns the physics and
the autopilot and has no socket or clock. ``sitl_plant.link.server.PlantServer`` is the one
single-threaded loop that ticks the vehicle, paces it against the wall clock (or locksteps it
with the companion), and speaks MAVLink on three UDP links (GCS, API, companion). See
docs/mavlink.md for the protocol surface and docs/ARCHITECTURE.md for the contracts.

pymavlink chooses its protocol version from the ``MAVLINK20`` environment variable at import
time, so it is set here, before anything in this package imports pymavlink.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
