"""bench/releases.py keeps off the seeds of the figures of record, and names the bands it counts."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def rel(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import releases

    return releases


def test_it_refuses_a_seed_of_the_figures_of_record(rel):
    with pytest.raises(SystemExit, match="20000 is a seed of the figures of record"):
        rel.main(["--seeds", "3,20000"])


def test_the_bands_split_at_the_lay_down_threshold(rel):
    band = lambda mm: next(name for lim, name in rel.HEIGHTS if mm < lim * 1e3)  # noqa: E731
    assert band(0.3) == "at the release pose"
    assert band(49.9) == "touched < 5 cm above"
    assert band(50.0) == band(160.0) == "touched >= 5 cm above"
    assert rel.LAY_MIN * 1e3 == 50.0
