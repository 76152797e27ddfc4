"""The controller's checkpoint (holdsited --checkpoint / --resume): what a restarted controller
reads back is what the dead one had, bit for bit; a bad checkpoint is refused naming the file and
line. The restart itself, on real processes: tests/faults/test_cell_faults.py."""

from __future__ import annotations

import pytest

from holdsite import _core, faults

pytest.importorskip("holdsite.sim")


def _session_with_checkpoint(tmp_path, cycles):
    from holdsite.harness import Session
    from holdsite.sim import parse_parts

    s = Session(seed=faults.SEED, parts=parse_parts("connecting_rod:2"), config=faults.SHORT)
    cp = tmp_path / "a.checkpoint"
    s.controller.set_checkpoint(str(cp))
    for _ in range(cycles):
        assert s.run_cycle()
    return s, cp


def test_checkpoint_round_trip_is_exact(tmp_path):
    s, cp = _session_with_checkpoint(tmp_path, 2)
    assert cp.exists() and s.controller.checkpoints_written >= 2  # after calibration, after each attempt
    assert not (tmp_path / "a.checkpoint.tmp").exists()  # renamed into place
    first = cp.read_text()
    # A second controller on a bus of its own reads it and writes it again: the same text but for
    # its restart count (resumes + 1) and the ids (unchanged until it adopts the cell's).
    other = _core.Controller(_core.Bus("memq://"), faults.SHORT)
    other.resume_from(str(cp))
    assert other.resumes == 1
    other.write_checkpoint(str(tmp_path / "b.checkpoint"))
    again = (tmp_path / "b.checkpoint").read_text()
    a, b = first.splitlines(), again.splitlines()
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if x.startswith("counters"):
            assert x.split()[:5] == y.split()[:5] and int(y.split()[5]) == int(x.split()[5]) + 1
        else:
            assert x == y  # camera models to 17 digits, failure memories, statistics, position
    # And the camera models are the same numbers, not just the same text.
    for b_ in (0, 1):
        m1, m2 = s.controller.camera(b_), other.camera(b_)
        assert m1.line_of_sight(40.5, 71.25) == m2.line_of_sight(40.5, 71.25)
    assert other.stats()["attempts"] == s.controller.stats()["attempts"]


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory):
    _, cp = _session_with_checkpoint(tmp_path_factory.mktemp("cp"), 2)
    return cp.read_text()


@pytest.mark.parametrize("edit, says", [
    (lambda t: t.replace("holdsite-checkpoint 1", "holdsite-checkpoint 7"), "version 7"),
    (lambda t: t[: t.index("end")], "ends before its 'end' line"),
    (lambda t: t.replace("camera 1 ", "camera 3 "), "for bin 3"),
    (lambda t: "\n".join(l for l in t.splitlines() if not l.startswith("camera 1")), "no camera model for bin B"),
    (lambda t: t.replace("\nposition ", "\nposition x"), "bad numbers"),
])
def test_a_damaged_checkpoint_is_refused_naming_the_file_and_line(tmp_path, good_checkpoint, edit, says):
    bad = tmp_path / "bad.checkpoint"
    bad.write_text(edit(good_checkpoint))
    c = _core.Controller(_core.Bus("memq://"), faults.SHORT)
    with pytest.raises(ValueError) as e:
        c.resume_from(str(bad))
    assert f"--resume {bad}:" in str(e.value) and says in str(e.value), str(e.value)
