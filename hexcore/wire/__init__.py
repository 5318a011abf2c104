"""Wire contracts both ends of the companion link import (one home each, no I/O):

* :mod:`hexcore.wire.signing` — MAVLink 2 signing: the 2015 epoch, key files, the outgoing
  timestamp rule, verification with the new-stream window, and the rejected-stream watch;
* :mod:`hexcore.wire.ftc_status` — the companion's ``FTC_*`` status values and their codes;
* :mod:`hexcore.wire.engagement` — the plant's per-tick report of the override engagement;
* :mod:`hexcore.wire.motor_command` — the normalised motor command: ``MOTOR_STOP``, the
  command ↔ rpm map and the validity rule (the plant's vehicle and cascade, the companion's
  controllers, detector and link);
* :mod:`hexcore.wire.truth_schema` — the truth log's ``truth.csv`` columns and
  ``events.jsonl`` keys (the plant writes them, the missions' log readers read them).

tests/foundation/test_contracts.py fails when one of them is defined a second time elsewhere.
"""
