"""The results store: append, reload exactly, cut a partial line, one writer at a time."""

from __future__ import annotations

import math

import pytest

from hexcore.errors import ConfigError
from hexftc.campaign.episode import COLUMNS
from hexftc.campaign.store import Store


def _row(i: int, **kw) -> dict:
    r = {k: {"str": "", "int": 0, "float": math.nan, "bool": False}[t] for k, (t, _) in COLUMNS.items()}
    r.update(id=f"ep{i}", episode=i, wind_m_s=0.1 * i, max_err_horizontal_m=1 / 3 + i,
             survived=i % 2 == 0, strategy="auto", **kw)
    return r


def test_rows_come_back_bit_identical(tmp_path):
    with Store(tmp_path) as s:
        for i in range(5):
            s.append(_row(i, power_W=math.pi * 1e-7 * i))
        mem = dict(s.rows)
    with Store(tmp_path) as s2:
        assert set(s2.rows) == {f"ep{i}" for i in range(5)}
        for k, r in s2.rows.items():
            for c, v in r.items():
                w = mem[k][c]
                assert (v == w) or (isinstance(v, float) and math.isnan(v) and math.isnan(w)), c
        assert math.isnan(s2.rows["ep3"]["isolation_ms"])  # NaN stored as null, read as NaN
    assert "NaN" not in (tmp_path / "journal.jsonl").read_text()


def test_partial_last_line_is_dropped_and_the_episode_flown_again(tmp_path):
    with Store(tmp_path) as s:
        s.append(_row(0))
        s.append(_row(1))
    p = tmp_path / "journal.jsonl"
    data = p.read_bytes()
    p.write_bytes(data[:-25])  # a kill in the middle of the second line
    with Store(tmp_path) as s:
        assert s.dropped_partial == 1 and set(s.rows) == {"ep0"}
        s.append(_row(1))
    with Store(tmp_path) as s:
        assert set(s.rows) == {"ep0", "ep1"} and s.dropped_partial == 0
        assert len(p.read_text().splitlines()) == 2


def test_fresh_discards_and_garbage_is_counted(tmp_path):
    with Store(tmp_path) as s:
        s.append(_row(0))
    with open(tmp_path / "journal.jsonl", "a") as f:
        f.write("{not json}\n")
    with Store(tmp_path) as s:
        assert s.bad_lines == 1 and "ep0" in s
    with Store(tmp_path, fresh=True) as s:
        assert not s.rows


def test_one_writer_per_directory(tmp_path):
    with Store(tmp_path):
        with pytest.raises(ConfigError, match="another hexftc campaign is writing"):
            Store(tmp_path)
    with Store(tmp_path):  # released
        pass
