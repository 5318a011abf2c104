"""A paper's airframe may lift the gyration bound, and only that one, by saying why."""

from __future__ import annotations

from importlib import resources

import pytest

from hexcore.airframe import load_airframe
from hexcore.errors import HexftcError


def _text() -> str:
    return (resources.files("hexcore") / "airframes" / "quad-seed004.toml").read_text()


def test_seed004_quadrotor_loads_with_its_exemption():
    af = load_airframe("quad-seed004")
    assert af.mass_kg == 2.0
    assert af.body.inertia_B_kg_m2[0, 0] == pytest.approx(1.2416)
    assert af.body.inertia_B_kg_m2[2, 2] == pytest.approx(2.4832)
    assert af.paper_exemption.startswith("gyration:")
    assert load_airframe("quad-seed000").paper_exemption == ""


def test_without_the_exemption_the_papers_inertia_is_rejected(tmp_path):
    lines = [ln for ln in _text().splitlines() if not ln.startswith("paper_exemption")]
    p = tmp_path / "q.toml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(HexftcError, match="radius of gyration"):
        load_airframe(str(p))


def test_an_exemption_of_another_bound_is_rejected(tmp_path):
    p = tmp_path / "q.toml"
    p.write_text(_text().replace('paper_exemption = "gyration:', 'paper_exemption = "thrust:'))
    with pytest.raises(HexftcError, match="paper_exemption"):
        load_airframe(str(p))
