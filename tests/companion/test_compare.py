"""hexftc compare: the flights run the named controllers on the same plant and are scored."""

from __future__ import annotations

import pytest

from hexftc.compare import fly_circle, fly_square, table, with_top_speed


@pytest.mark.slow
def test_compare_flights_are_scored_and_tabled():
    rows = [fly_circle("seed004", duration_s=3.0), fly_circle("cascade", duration_s=3.0,
                                                               airframe="hex-seed000"),
            fly_square("seed002", duration_s=3.0, payload=False)]
    assert [r["controller"] for r in rows] == ["seed004", "cascade", "seed002"]
    assert all(not r["aborted"] for r in rows)
    # the same initial state for both circle flights: on the circle, 1 m/s along it
    assert rows[0]["cross_track_late_max_m"] < 0.1 and rows[1]["cross_track_late_max_m"] < 0.2
    text = table(rows)
    assert "seed004-alpha3" in text and "seed002-square" in text


def test_stronger_motors_variant():
    af = with_top_speed("quad-seed004", 12000.0)
    assert af.name == "quad-seed004@12000rpm"
    assert af.thrust_to_weight == pytest.approx(5.2550, abs=1e-3)
