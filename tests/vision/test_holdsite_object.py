"""holdsite.Holdsite, the plain CPython object detect() returns (src/python/holdsite_object.cpp):
its fields are the detector's, it is read-only, it cannot be made by hand, it goes back into the
bindings that take holdsites, and making and dropping many of them leaks nothing."""

import copy
import gc
import pickle
import sys
import tracemalloc

import numpy as np
import pytest

import holdsite
from holdsite import _core
from holdsite import synthetic as syn

FIELDS = {
    "x": int, "y": int, "cx": float, "cy": float, "angle_deg": float, "magnitude": float, "rank": int,
    "ambiguous": bool, "r0": float, "r90": float, "r45": float, "r135": float, "angle_paper": float,
    "angle_steerable": float, "angle_harmonic": float, "plus": float, "jaw_neg": float, "jaw_pos": float,
    "clearance": float, "footprint_checked": bool, "finger_room": float, "score": float, "pj_rank": int,
}


@pytest.fixture(scope="module")
def pile():
    return syn.render_bars((128, 128), syn.random_pile((128, 128), n=10, seed=3), c_w=3.0, noise=2.0, seed=3)


def test_fields_have_their_types_and_agree_with_to_dict(pile):
    sites = holdsite.detect(pile)
    assert len(sites) >= 3
    for i, h in enumerate(sites):
        assert type(h) is holdsite.Holdsite
        for name, kind in FIELDS.items():
            assert type(getattr(h, name)) is kind, name
        d = h.to_dict()
        assert {k: getattr(h, k) for k in d} == d
        assert set(d) == {"x", "y", "angle_deg", "magnitude", "rank", "cx", "cy", "clearance"}
        assert h.rank == i + 1
        assert 0.0 <= h.angle_deg < 180.0
        assert repr(h) == f"Holdsite(rank={h.rank}, x={h.x}, y={h.y}, angle_deg={h.angle_deg:.2f}, magnitude={h.magnitude:.3f})"


def test_measure_fills_every_estimate_the_same_way(pile):
    det = holdsite.Detector(holdsite.DetectorConfig(), pile.shape)
    top = det.detect(pile)[0]
    m = det.measure(pile, top.x, top.y)
    assert type(m) is holdsite.Holdsite
    assert (m.x, m.y) == (top.x, top.y)
    # measure() fills all three estimates; the harmonic one is detect()'s default.
    assert m.angle_harmonic == pytest.approx(top.angle_harmonic, abs=1e-9)
    assert {m.angle_paper, m.angle_steerable} != {0.0}


def test_read_only_and_not_made_by_hand(pile):
    h = holdsite.detect(pile)[0]
    with pytest.raises(AttributeError):
        h.x = 3
    with pytest.raises(AttributeError):
        h.new_field = 1
    with pytest.raises(TypeError, match="come from detect"):
        holdsite.Holdsite()
    with pytest.raises(TypeError):
        class Sub(holdsite.Holdsite):  # noqa: F841 - the type is final
            pass


def test_goes_back_into_the_bindings_that_take_holdsites(pile):
    sites = holdsite.detect(pile)
    over = _core.draw_overlay(pile, sites, 9, 4, 7, 2, False)
    assert over.shape == (256, 256, 3) and over.dtype == np.uint8
    # An overlay of the first three differs from one of all of them: the list was read.
    assert not np.array_equal(over, _core.draw_overlay(pile, sites[:3], 9, 4, 7, 2, False))
    made = _core.make_holdsite(10, 20, 45.0, 12.5, 1)
    assert (made.x, made.y, made.cx, made.cy, made.angle_deg, made.magnitude, made.rank) == (10, 20, 10.0, 20.0, 45.0, 12.5, 1)
    with pytest.raises(TypeError):
        _core.draw_overlay(pile, [sites[0], {"x": 1, "y": 2}], 9, 4, 7, 2, False)


def test_pickles_and_copies_with_every_field(pile):
    # A Dask task that returns holdsites sends them pickled.
    det = holdsite.Detector(holdsite.DetectorConfig(), pile.shape)
    sites = det.detect(pile) + [det.measure(pile, 40, 40)]
    for h in sites:
        for back in (pickle.loads(pickle.dumps(h)), copy.copy(h), copy.deepcopy(h)):
            assert type(back) is holdsite.Holdsite and back is not h
            assert {k: getattr(back, k) for k in FIELDS} == {k: getattr(h, k) for k in FIELDS}
    with pytest.raises(ValueError, match="23 fields"):
        _core._holdsite_from_fields((1, 2, 3))


def test_many_calls_leak_neither_objects_nor_memory(pile):
    det = holdsite.Detector(holdsite.DetectorConfig(), pile.shape)
    for _ in range(200):  # warm up: the detector's list and the allocator's pools
        det.detect(pile)
    gc.collect()
    type_refs = sys.getrefcount(holdsite.Holdsite)
    for _ in range(2000):
        det.detect(pile)
    gc.collect()
    # Each object holds a reference to its type and gives it back when it goes. (Counted outside
    # the assert: pytest's rewrite keeps its operands alive.)
    refs_after = sys.getrefcount(holdsite.Holdsite)
    assert refs_after == type_refs
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(5000):
            det.detect(pile)
        gc.collect()
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    # Each call makes five objects of ~250 bytes: a leak would be > 6 MB here.
    assert after - before < 64 * 1024
