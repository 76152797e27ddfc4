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
    assert gray.shape == (172, 172) and gray.dtype == np.uint8 and gray.std() > 10
    assert dep.shape == (172, 172) and dep.dtype == np.uint16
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
