"""Bad input gets a clear error naming the input and what was expected — never a crash."""

import numpy as np
import pytest

import holdsite

GOOD = np.zeros((32, 32), np.uint8)


@pytest.mark.parametrize(
    "image, words",
    [
        (np.zeros((32, 32), np.float64), ["dtype", "uint8", "float64", "depth_to_uint16"]),
        (np.zeros((32, 32), np.int32), ["dtype", "uint8", "int32"]),
        (np.zeros((32, 32, 3), np.uint8), ["3 channels", "single-channel"]),
        (np.zeros((0, 32), np.uint8), ["empty"]),
        (np.zeros((8, 8), np.uint8), ["smaller than the filter window", "15x15"]),
        (np.zeros((32, 64), np.uint8)[:, ::2], ["C-contiguous", "ascontiguousarray"]),
        (np.zeros(32, np.uint8), ["2-D"]),
    ],
)
def test_bad_images(image, words):
    with pytest.raises(ValueError) as info:
        holdsite.detect(image)
    for w in words:
        assert w in str(info.value), str(info.value)
    with pytest.raises(ValueError):
        holdsite.pj_response(image, 9, 4, 7)


def test_not_an_array():
    with pytest.raises(TypeError, match="NumPy array"):
        holdsite.detect([[1, 2], [3, 4]])


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(W=8), ["W", "odd", "8"]),
        (dict(Lp=6), ["Lp", "odd", "6"]),
        (dict(Lm=0), ["Lm", "0", "1..4095"]),
        (dict(S=0), ["S", "0"]),
        (dict(S=1000), ["S", "1000"]),
        (dict(T=0.0), ["T", "0.0", "(0.0, 1000000.0]"]),
        (dict(T=float("nan")), ["T"]),
        (dict(D=-1.0), ["D"]),
        (dict(stride=0), ["stride"]),
        (dict(angle_method="best"), ["angle_method", "harmonic", "paper", "steerable"]),
        (dict(rank="best"), ["rank", "magnitude", "clearance"]),
        (dict(candidates=0), ["candidates", "1..64", "0"]),
        (dict(candidates=65), ["candidates", "65"]),
    ],
)
def test_bad_config(kwargs, words):
    with pytest.raises(ValueError) as info:
        holdsite.DetectorConfig(**kwargs)
    assert isinstance(info.value, holdsite.ConfigError)
    for w in words:
        assert w in str(info.value)


def test_config_is_keyword_only_with_documented_defaults():
    c = holdsite.DetectorConfig()
    assert (c.W, c.Lm, c.Lp, c.S, c.stride) == (9, 4, 7, 5, 2)
    with pytest.raises(TypeError):
        holdsite.DetectorConfig(9, 4, 7)


def test_detector_shape_and_dtype_mismatch():
    det = holdsite.Detector(holdsite.DetectorConfig(), (32, 32))
    with pytest.raises(ValueError, match=r"shape \(32, 32\)"):
        det.detect(np.zeros((40, 32), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        det.detect(np.zeros((32, 32), np.uint16))
    with pytest.raises(ValueError, match="dtype"):
        holdsite.Detector(holdsite.DetectorConfig(), (32, 32), "float32")


def test_window_too_large_for_16_bit_fixed_point():
    with pytest.raises(ValueError, match="too large for 32-bit fixed point"):
        holdsite.Detector(holdsite.DetectorConfig(W=41, Lm=20, Lp=41), (200, 200), "uint16")


def test_nan_in_float_depth():
    depth = np.ones((32, 32))
    depth[3, 4] = np.nan
    with pytest.raises(ValueError, match=r"NaN.*row 3, col 4"):
        holdsite.depth_to_uint16(depth)


def test_not_an_image_file(tmp_path):
    bogus = tmp_path / "notes.png"
    bogus.write_text("this is not a PNG")
    with pytest.raises(ValueError, match="notes.png"):
        holdsite.read_image(bogus)
    with pytest.raises(FileNotFoundError, match="missing.png"):
        holdsite.read_image(tmp_path / "missing.png")
    with pytest.raises(ValueError, match="directory"):
        holdsite.read_image(tmp_path)


def test_colour_file_is_refused(tmp_path):
    path = tmp_path / "colour.png"
    holdsite.write_image(path, np.zeros((20, 20, 3), np.uint8))
    with pytest.raises(ValueError, match="3 channels"):
        holdsite.read_image(path)


def test_measure_outside_margin():
    det = holdsite.Detector(holdsite.DetectorConfig(), (32, 32))
    with pytest.raises(ValueError, match="margin"):
        det.measure(GOOD, 2, 16)


def test_failure_memory_non_finite_site():
    with pytest.raises(ValueError, match="finite"):
        holdsite.FailureMemory().record_failure(float("inf"), 3)
