"""holdsite.detect keeps the detectors it configures: the same answers as a fresh Detector, for
any mix of configs, shapes and dtypes, and from several threads at once."""

import threading

import numpy as np
import pytest

import holdsite
from holdsite import synthetic as syn


def _fresh(img, cfg=None):
    return holdsite.Detector(cfg or holdsite.DetectorConfig(), img.shape, img.dtype.name).detect(img)


def _key(sites):
    return [(h.x, h.y, h.rank, h.angle_deg, h.magnitude, h.cx, h.cy) for h in sites]


def _scenes():
    out = []
    for seed, shape in ((1, (128, 128)), (2, (96, 140)), (3, (128, 128))):
        img = syn.render_bars(shape, syn.random_pile(shape, n=8, seed=seed), c_w=3.0, noise=2.0, seed=seed)
        out += [img, (img.astype(np.uint16) * 257)]
    return out


def test_reused_detectors_answer_as_fresh_ones():
    configs = [None, holdsite.DetectorConfig(S=3, angle_method="paper"), holdsite.DetectorConfig(rank="magnitude")]
    scenes = _scenes()
    for _ in range(2):  # the second pass runs on detectors kept by the first
        for cfg in configs:
            for img in scenes:
                assert _key(holdsite.detect(img, cfg)) == _key(_fresh(img, cfg))
    # An equal but distinct config object gets its own detector, with the same answers.
    assert _key(holdsite.detect(scenes[0], holdsite.DetectorConfig(S=3, angle_method="paper"))) == _key(_fresh(scenes[0], configs[1]))


def test_failure_memory_still_counts_one_image_per_call():
    img = _scenes()[0]
    mem = holdsite.FailureMemory(images=2, max_failures=5)
    first = holdsite.detect(img, memory=mem)[0]
    mem.record_failure(first.x, first.y)
    for _ in range(2):  # inhibited for the next two images
        top = holdsite.detect(img, memory=mem)[0]
        assert (top.x, top.y) != (first.x, first.y)
    top = holdsite.detect(img, memory=mem)[0]
    assert (top.x, top.y) == (first.x, first.y)


def test_bad_input_still_named():
    with pytest.raises(TypeError, match="image must be a NumPy array"):
        holdsite.detect([[1, 2], [3, 4]])
    with pytest.raises(ValueError, match="C-contiguous"):
        holdsite.detect(np.zeros((64, 64), np.uint8)[:, ::2])


def test_bad_input_right_after_a_good_call_is_named_and_leaves_the_cache_whole():
    img = _scenes()[0]
    want = _key(holdsite.detect(img))
    # Each of these reaches the last detector's fast path first, which hands it on.
    bad = [([[1, 2], [3, 4]], TypeError, "image must be a NumPy array"),
           (np.zeros((128, 256), np.uint8)[:, ::2], ValueError, "C-contiguous"),  # the right shape, strided
           (np.zeros(img.shape, np.float32), ValueError, "dtype uint8"),
           (np.zeros((128, 128, 3), np.uint8), ValueError, "3 channels"),
           (np.zeros((0, 128), np.uint8), ValueError, "empty")]
    for image, kind, message in bad:
        with pytest.raises(kind, match=message):
            holdsite.detect(image)
        # The detector is in the cache once, not both kept as the last one and filed away.
        last = holdsite._LAST
        assert last is None or all(e is not last for e in holdsite._DETECTORS.values())
        assert _key(holdsite.detect(img)) == want
    # A strided view of the configured shape is refused by the fast path itself.
    with pytest.raises(ValueError, match="C-contiguous"):
        holdsite.detect(np.zeros((128, 256), np.uint8)[:, ::2])
    assert _key(holdsite.detect(img)) == want
    # A memory that is none names itself, on the fast path and the configuring one alike.
    for call in (lambda m: holdsite.detect(img, memory=m), lambda m: holdsite.detect(np.ascontiguousarray(img[:100]), memory=m),
                 lambda m: holdsite.Detector(holdsite.DetectorConfig(), img.shape).detect(img, m)):
        with pytest.raises(TypeError, match="memory must be a holdsite.FailureMemory or None, got str"):
            call("not a memory")
    assert _key(holdsite.detect(img)) == want
    # Another shape and back: each answered by its own detector.
    other = np.ascontiguousarray(img[:96, :120])
    assert _key(holdsite.detect(other)) == _key(_fresh(other))
    assert _key(holdsite.detect(img)) == want


def test_threads_calling_detect_at_once_get_their_own_answers():
    scenes = _scenes()
    want = [_key(_fresh(img)) for img in scenes]
    errors = []

    def worker(k):
        for i in range(40):
            j = (k + i) % len(scenes)
            if _key(holdsite.detect(scenes[j])) != want[j]:
                errors.append((k, j))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
