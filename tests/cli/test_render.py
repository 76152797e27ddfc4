"""`holdsite render`: files written, deterministic bytes, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

import holdsite
from holdsite.cli import main

pytest.importorskip("holdsite.sim")  # holdsite render needs the simulated cell (ODE)


def test_render_writes_gray_and_depth_deterministically(tmp_path):
    out, depth = tmp_path / "bin.png", tmp_path / "bin_d.png"
    assert main(["render", "--seed", "3", "--parts", "connecting_rod:6", str(out), "--depth", str(depth)]) == 0
    gray, dep = holdsite.read_image(out), holdsite.read_image(depth)
    assert gray.shape == (128, 128) and gray.dtype == np.uint8 and gray.std() > 10
    assert dep.shape == (128, 128) and dep.dtype == np.uint16
    again = tmp_path / "again.png"
    assert main(["render", "--seed", "3", "--parts", "connecting_rod:6", str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()
    assert main(["render", "--seed", "4", "--parts", "connecting_rod:6", str(again)]) == 0
    assert again.read_bytes() != out.read_bytes()


def test_render_mixed_parts_bin_b_and_size(tmp_path):
    out = tmp_path / "b.png"
    assert main(["render", "--parts", "yoke:2,cylinder:1", "--bin", "B", "--size", "64", str(out)]) == 0
    assert holdsite.read_image(out).shape == (64, 64)


def test_render_bad_parts_are_clear_errors(tmp_path, capsys):
    out = str(tmp_path / "x.png")
    assert main(["render", "--parts", "piston:3", out]) == 2
    assert "unknown part type 'piston'" in capsys.readouterr().err
    assert main(["render", "--parts", "connecting_rod:-1", out]) == 2
    assert "must be >= 0" in capsys.readouterr().err
    assert main(["render", "--parts", "connecting_rod", out]) == 2
    assert "TYPE:COUNT" in capsys.readouterr().err


def test_render_field_and_size_give_the_wide_camera(tmp_path, capsys):
    # The cell's camera: 128 px over the floor; the wide one: 176 px over the whole opening. The
    # same 2.81 mm a pixel, so the floor's middle is the same picture in both.
    wide, floor = tmp_path / "w.png", tmp_path / "f.png"
    assert main(["render", "--seed", "5", "--parts", "connecting_rod:8", "--size", "176", "--field", "0.495", str(wide)]) == 0
    assert main(["render", "--seed", "5", "--parts", "connecting_rod:8", str(floor)]) == 0
    w, f = holdsite.read_image(wide), holdsite.read_image(floor)
    assert w.shape == (176, 176) and f.shape == (128, 128)
    assert np.abs(w[24:152, 24:152].astype(int) - f.astype(int)).mean() < 6
    # The rims of the walls are in the wide view (brighter than the dark floor beside them).
    assert w[:, 2].mean() > f[:, 2].mean() + 5
    for bad in ("0", "-0.4", "2", "nan"):
        assert main(["render", "--field", bad, str(tmp_path / "x.png")]) == 2
        assert "camera.field" in capsys.readouterr().err
