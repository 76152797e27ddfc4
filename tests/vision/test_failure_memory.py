import numpy as np
import pytest

import holdsite
from holdsite import reference as ref
from holdsite import synthetic as syn


def scene():
    return syn.render_bars((64, 64), [syn.Bar(20, 32, 0, 7, 30), syn.Bar(44, 32, 90, 7, 30, reflectance=0.8)])


def test_failure_inhibits_for_k_images_then_expires():
    img = scene()
    cfg = holdsite.DetectorConfig(S=1)
    mem = holdsite.FailureMemory(radius=8, images=2, max_failures=3)
    first = holdsite.detect(img, cfg, mem)[0]
    mem.record_failure(first.x, first.y)
    seen = [(h.x, h.y) for _ in range(4) for h in holdsite.detect(img, cfg, mem)]
    # Two images skip the failed site's disc, then it comes back.
    for x, y in seen[:2]:
        assert (x - first.x) ** 2 + (y - first.y) ** 2 > 8**2
    assert seen[2] == (first.x, first.y) == seen[3]


def test_repeated_failure_is_permanent_until_cleared():
    img = scene()
    cfg = holdsite.DetectorConfig(S=1)
    mem = holdsite.FailureMemory(radius=8, images=1, max_failures=2)
    best = holdsite.detect(img, cfg, mem)[0]
    assert not mem.record_failure(best.x, best.y)
    for _ in range(3):
        holdsite.detect(img, cfg, mem)
    assert mem.record_failure(best.x + 1, best.y)  # same site (within r): second failure
    for _ in range(10):
        h = holdsite.detect(img, cfg, mem)[0]
        assert (h.x - best.x) ** 2 + (h.y - best.y) ** 2 > 8**2
    assert mem.sites[0]["permanent"]
    mem.clear()
    h = holdsite.detect(img, cfg, mem)[0]
    assert (h.x, h.y) == (best.x, best.y)


def test_false_holdsite_cannot_hold_the_cell():
    # An "empty bin" with one bright mark: the only holdsite. Retried, it must end inhibited.
    img = np.full((48, 48), 30, np.uint8)
    img[20:28, 21:28] = 200
    mem = holdsite.FailureMemory(radius=6, images=2, max_failures=2)
    attempts = 0
    for _ in range(20):
        sites = holdsite.detect(img, holdsite.DetectorConfig(), mem)
        for h in sites:
            attempts += 1
            mem.record_failure(h.x, h.y)
    assert holdsite.detect(img, holdsite.DetectorConfig(), mem) == []
    assert attempts <= 2 * 5  # bounded: each distinct site fails at most max_failures times


def test_mask_matches_reference_twin():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (40, 40), dtype=np.uint8)
    mem, twin = holdsite.FailureMemory(radius=5.5, images=2), ref.FailureMemoryRef(radius=5.5, images=2)
    for x, y in ((10, 10), (25, 18), (30, 30)):
        mem.record_failure(x, y)
        twin.record_failure(x, y)
    for _ in range(3):
        got = holdsite.detect(img, holdsite.DetectorConfig(S=8, T=1.0, D=4.0), mem)
        want = ref.detect(img, S=8, T=1.0, D=4.0, memory=twin)
        assert [(h.x, h.y) for h in got] == [(w["x"], w["y"]) for w in want]


def test_capacity_overflow_is_counted_not_silent():
    mem = holdsite.FailureMemory(radius=1, images=5, max_failures=1, capacity=2)
    for x in (0, 10, 20):
        mem.record_failure(x, 0)
    assert len(mem) == 2 and mem.dropped == 1


@pytest.mark.parametrize("kwargs", [dict(radius=-1), dict(images=-1), dict(max_failures=0), dict(capacity=0),
                                    dict(radius=float("nan"))])
def test_bad_memory_config(kwargs):
    with pytest.raises(ValueError):
        holdsite.FailureMemory(**kwargs)


def test_a_failure_near_the_rim_of_a_remembered_disc_is_inhibited_where_it_happened():
    # Seed 4's mixed bin (issue 13): a failure at (10, 57), then the same holdsite at (7, 62), within
    # r = 6 of the first, so it counted for (10, 57); but that disc does not reach the peak's grid
    # cell (7, 63), and the holdsite came back at every image, however often it failed.
    mem = holdsite.FailureMemory(radius=6, images=3, max_failures=2)
    mem.record_failure(10, 57)
    assert mem.record_failure(7, 62)  # the site's second failure: permanent
    for _ in range(10):
        mem.advance()
    assert mem.inhibited(7, 63) and mem.inhibited(10, 57)
    # A failure close to the site's centre (within r/2) stays one entry.
    mem = holdsite.FailureMemory(radius=6, images=3, max_failures=2)
    mem.record_failure(10, 57)
    mem.record_failure(11, 58)
    assert len(mem) == 1 and mem.sites[0]["failures"] == 2


def test_memory_matches_its_twin_on_random_failures():
    rng = np.random.default_rng(13)
    for trial in range(20):
        r = float(rng.uniform(2, 9))
        mem = holdsite.FailureMemory(radius=r, images=2, max_failures=3, capacity=4096)
        twin = ref.FailureMemoryRef(radius=r, images=2, max_failures=3)
        for _ in range(40):
            x, y = (int(v) for v in rng.integers(0, 40, 2))
            assert mem.record_failure(x, y) == twin.record_failure(x, y)
            if rng.random() < 0.3:
                mem.advance()
                twin.advance()
        probe = [(x, y) for x in range(40) for y in range(40)]
        assert [mem.inhibited(x, y) for x, y in probe] == [twin.inhibited(x, y) for x, y in probe], trial
