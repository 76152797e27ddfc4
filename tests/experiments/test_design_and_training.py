"""Matched filters from models, the rescoring stage, and learning from failed grasps (issue 7)."""

import copy
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import holdsite
from holdsite import _core, design, reference, train

pytest.importorskip("holdsite.sim")
from holdsite.harness import Session, config_text  # noqa: E402
from holdsite.sim import Cell  # noqa: E402
from conftest import NO_MULTICAST, on_the_bus, udp_works  # noqa: E402

SCALE_MM = 360.0 / 128  # bin floor = field of view, 128 px


# --- pattern from models ---------------------------------------------------------------------

def test_designed_pj_sizes_for_the_connecting_rod_follow_the_geometry():
    f = design.design("connecting_rod", "pj")
    assert Cell(seed=0).shaft_width == pytest.approx(0.020)
    assert f.mm_per_px == pytest.approx(SCALE_MM)
    # Lp: the 20 mm shaft in pixels, nearest odd: 20 / 2.8125 = 7.1 → 7.
    assert 20 / SCALE_MM == pytest.approx(7.11, abs=0.01)
    assert f.Lp == 7
    assert f.geometry["rendered_width_px"] == pytest.approx(20 / SCALE_MM, abs=0.3)
    # Lm: from the shaft's edge (10 mm) to a finger's outer face (15 mm + 8 mm): the band must
    # reach (15 + 8) / 2.8125 = 8.18 px from the centre, i.e. 8.18 − 3.5 = 4.68 → 5 px.
    assert f.Lm == math.ceil((15 + 8) / SCALE_MM - f.Lp / 2)
    assert f.Lm == 5
    # W: a 16 mm finger = 5.7 px, covered by the next odd size.
    assert f.W == 7
    assert f.shape == (f.W + 2, f.Lp + 2 * f.Lm + 2)


def test_designed_pattern_is_the_section_between_free_jaw_regions():
    f = design.design("connecting_rod", "pj")
    P = f.pattern
    rows, cols = P.shape
    c = (cols - 1) // 2
    assert np.allclose(P, P[0])  # the shaft runs across the window: every row the same
    prof = P[0]
    assert np.allclose(prof, prof[::-1])  # symmetric about the window's centre
    # The shaft's top: 255·gain·c (Eq. 11 with cos a = 1, depth 0), gain 1.15, reflectance 0.72.
    assert prof[c] == pytest.approx(255 * 1.15 * 0.72, rel=1e-6)
    # Where the jaws go down: the surface the rod lies on, 12 mm lower (Eq. 12: e^(-3·0.012/0.1)).
    assert prof[0] == pytest.approx(255 * 1.15 * 0.72 * math.exp(-3 * 0.012 / 0.10), rel=1e-6)
    jaw = np.abs(np.arange(cols) - c) >= f.Lp / 2 + 1  # a blur radius beyond the edge
    assert (prof[jaw] < prof[c] * 0.8).all()


def test_other_parts_and_hands_design():
    y = design.design("yoke", "pj")
    assert (y.W, y.Lm, y.Lp) == (7, 5, 7)  # 20 mm arms, same hand
    cyl = design.design("cylinder", "pj-wide")
    # A 60 mm round section seen under cos²·exp(-3d/c_w): its bright part is narrower than 60 mm.
    assert cyl.Lp < 60 / SCALE_MM and cyl.Lp >= 11
    with pytest.raises(ValueError, match="narrower"):
        design.design("cylinder", "pj")
    with pytest.raises(ValueError, match="unknown part"):
        design.design("bolt")


def test_filter_file_round_trip_python_and_cpp(tmp_path):
    f = design.design()
    path = tmp_path / "rod.json"
    written = design.save_filter(f, path)
    assert (tmp_path / "rod.png").exists() and len(written) == 2
    g = design.load_filter(path)
    assert (g.W, g.Lm, g.Lp, g.part) == (f.W, f.Lm, f.Lp, "connecting_rod")
    assert np.array_equal(g.template, f.template) and np.array_equal(g.pattern, f.pattern)
    c = _core.read_filter_file(str(path))
    assert (c["W"], c["Lm"], c["Lp"], c["score"]) == (f.W, f.Lm, f.Lp, "ncc")
    assert np.array_equal(c["template"], f.template)


def _corrupt(tmp_path, name, edit):
    doc = design.design().to_json()
    edit(doc)
    p = tmp_path / name
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return str(p)


@pytest.mark.parametrize("name, edit, match", [
    ("fmt.json", lambda d: d.update(format="png"), "not a holdsite filter file"),
    ("ver.json", lambda d: d.update(version=7), "version"),
    ("size.json", lambda d: d["template"]["data"].pop(), "rows × cols"),
    ("pj.json", lambda d: d["pj"].update(W=0), "pj.W"),
    ("zero.json", lambda d: d["template"].update(data=[0.0] * len(d["template"]["data"])), "all zeros"),
])
def test_bad_filter_files_are_refused_by_both_readers(tmp_path, name, edit, match):
    path = _corrupt(tmp_path, name, edit)
    with pytest.raises(ValueError, match=match) as e1:
        design.load_filter(path)
    with pytest.raises(ValueError, match=match) as e2:
        _core.read_filter_file(path)
    assert name in str(e1.value) and name in str(e2.value)


def test_missing_and_non_json_filter_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.json"):
        design.load_filter(tmp_path / "nope.json")
    with pytest.raises(ValueError, match="nope.json"):
        _core.read_filter_file(str(tmp_path / "nope.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json.*not a holdsite filter file"):
        design.load_filter(bad)
    with pytest.raises(ValueError, match="bad.json.*not a holdsite filter file"):
        _core.read_filter_file(str(bad))


# --- the rescoring stage ----------------------------------------------------------------------

@pytest.mark.parametrize("score", ["ncc", "mf"])
def test_cpp_rescorer_matches_direct_summation(score):
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (40, 50)).astype(np.uint8)
    tmpl = rng.normal(100, 30, (5, 9))
    r = _core.Rescorer(tmpl, score)
    for x, y, a in [(25.0, 20.0, 0.0), (3.0, 2.0, 33.3), (48.0, 39.0, 91.0), (10.0, 30.0, 179.5)]:
        want = reference.rescore_direct(img, x, y, a, tmpl, score)
        assert r.score(img, x, y, a) == pytest.approx(want, abs=1e-9)
        assert design.score_patch(design.sample_patch(img, x, y, a, tmpl.shape), tmpl, score) == pytest.approx(want, abs=1e-9)
    # Operations charged per candidate: 10 per bilinear tap + 40, and the score's own pass.
    per = 10 * tmpl.size + 40 + (5 if score == "ncc" else 2) * tmpl.size
    assert r.ops == 4 * per


def test_ncc_score_ignores_amplitude_and_level_and_prefers_the_pattern():
    f = design.design()
    img = np.full((60, 60), 40, np.uint8)
    img[:, 27:34] = 200  # a vertical bar 7 px wide: closing direction along x (angle 0)
    r = _core.Rescorer(f.template, "ncc")
    on = r.score(img, 30.0, 30.0, 0.0)
    across = r.score(img, 30.0, 30.0, 90.0)
    assert on > 0.95 and across < 0.5
    dim = (img.astype(float) * 0.5 + 20).astype(np.uint8)
    assert r.score(dim, 30.0, 30.0, 0.0) == pytest.approx(on, abs=0.02)


def test_detect_with_filter_reranks_the_pj_candidates():
    cell = Cell(seed=3, parts={"A": {"connecting_rod": 12}})
    img = cell.render("A")
    f = design.design()
    sites = design.detect(img, f, holdsite.DetectorConfig(angle_method="paper"), candidates=8)
    pj = holdsite.detect(img, holdsite.DetectorConfig(S=8, angle_method="paper"))
    assert {(d["x"], d["y"]) for d in sites} == {(h.x, h.y) for h in pj}
    scores = [d["score"] for d in sites]
    assert scores == sorted(scores, reverse=True)
    assert [d["rank"] for d in sites] == list(range(1, len(sites) + 1))
    for d in sites:
        assert d["score"] == pytest.approx(reference.rescore_direct(img, d["cx"], d["cy"], d["angle_deg"], f.template), abs=1e-9)


# --- the rescoring stage in the running cell --------------------------------------------------

def _first_analysis(s):
    while not s.vision["A"]:
        s.step(200)
    v = s.vision["A"][0]
    im = next(i for i in s.images["A"] if i.image_index == v.image_index)
    return v, np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width)


def test_cell_runs_the_rescoring_stage_and_charges_it(tmp_path):
    f = design.design()
    path = tmp_path / "rod.json"
    design.save_filter(f, path, png=False)
    cand = 6
    extra = {"detector": {"angle_method": "paper"}}
    s = Session(seed=5, parts={"connecting_rod": 6}, keep_images=50,
                config=config_text(f'[rescore]\nfilter = "{path}"\ncandidates = {cand}\n', extra=extra))
    v, img = _first_analysis(s)
    assert 1 <= v.num_holdsites <= cand
    got = [(h.x_px, h.y_px) for h in v.holdsites]
    # The same candidates as the PJ filter alone with S = candidates, re-ranked by the filter.
    pj = holdsite.detect(img, holdsite.DetectorConfig(S=cand, angle_method="paper"))
    assert set(got) == {(h.cx, h.cy) for h in pj}
    scores = [reference.rescore_direct(img, h.x_px, h.y_px, math.degrees(h.angle_rad), f.template) for h in v.holdsites]
    assert scores == sorted(scores, reverse=True)
    # The stage's cost is on the simulated clock: exactly its operations more than the PJ alone.
    plain = Session(seed=5, parts={"connecting_rod": 6}, keep_images=50,
                    config=config_text('[rescore]\nfilter = "none"\n', extra={"detector": {"angle_method": "paper", "S": cand}}))
    v0, img0 = _first_analysis(plain)
    assert np.array_equal(img0, img)
    n = f.template.size
    assert v.ops - v0.ops == v.num_holdsites * (15 * n + 40)
    assert v.analysis_seconds > v0.analysis_seconds
    # And the arm tries the re-ranked first.
    while not any(g.bin == 0 and g.image_index == v.image_index for g in s.grasps):
        assert s.run_cycle()
    g = next(g for g in s.grasps if g.bin == 0 and g.image_index == v.image_index)
    assert g.attempt == 1 and (g.x_px, g.y_px) == got[0]


def test_rescore_config_errors(tmp_path):
    with pytest.raises(ValueError, match=r"\[rescore\] filter.*missing.json"):
        Session(seed=1, parts={"connecting_rod": 1}, config=f'[rescore]\nfilter = "{tmp_path}/missing.json"\n')
    path = tmp_path / "rod.json"
    design.save_filter(design.design(), path, png=False)
    with pytest.raises(ValueError, match="candidates"):
        Session(seed=1, parts={"connecting_rod": 1}, config=f'[rescore]\nfilter = "{path}"\ncandidates = 40\n')
    with pytest.raises(ValueError, match="rescore.score"):
        Session(seed=1, parts={"connecting_rod": 1}, config=f'[rescore]\nfilter = "{path}"\nscore = "best"\n')
    text = _core.describe_controller_config()
    assert "[rescore]" in text and 'filter = "designed"' in text and "candidates = 10" in text


def test_pj_sizes_from_the_filter_file(tmp_path):
    path = tmp_path / "rod.json"
    design.save_filter(design.design(), path, png=False)
    s = Session(seed=5, parts={"connecting_rod": 3},
                config=f'[rescore]\nfilter = "{path}"\npj_sizes = true\ncandidates = 8\n')
    c = s.controller.detector_config
    assert (c.W, c.Lm, c.Lp, c.S) == (7, 5, 7, 8)
    assert s.controller.rescore_shape == (9, 19)
    off = Session(seed=5, parts={"connecting_rod": 3}, config='[rescore]\nfilter = "none"\n')
    assert (off.controller.detector_config.W, off.controller.rescore_shape) == (9, (0, 0))


# --- learning (Eqs. 13-17) --------------------------------------------------------------------

def test_update_equations_match_direct_dfts():
    rng = np.random.default_rng(3)
    f = design.design()
    f0 = copy.deepcopy(f)
    patches = [rng.normal(120, 40, f.shape) for _ in range(6)]
    patches.append(np.full(f.shape, 90.0))  # flat: no spectrum, W unchanged
    labels = [True, False, True, True, False, True, True]
    k = 0.3
    for b, bad in zip(patches, labels):
        train.update(f, b, bad, k)
    h_ref, W_ref = reference.train_direct(f0.pattern, f0.template, patches, labels, k)
    assert np.allclose(f.noise, W_ref, atol=1e-9 * W_ref.max())
    assert np.allclose(f.template, h_ref, atol=1e-9 * np.abs(h_ref).max())
    assert f.training["iterations"] == 7 and f.training["failures"] == 4


def test_initial_filter_is_eq15_and_training_converges_to_eq13_fixed_point():
    f = design.design()
    P = np.fft.fft2(f.pattern)
    H0 = np.fft.fft2(f.template)
    assert H0[0, 0] == pytest.approx(P[0, 0] / 2)  # 1 + δ(0,0) at DC
    assert np.allclose(H0.flat[1:], P.flat[1:])
    rng = np.random.default_rng(1)
    b = rng.normal(100, 20, f.shape)
    k, n = 0.2, 60
    for _ in range(n):
        train.update(f, b, True, k)
    B = train.patch_power(b)
    assert np.allclose(f.noise, (1 - (1 - k) ** n) * B)  # W⁽ⁿ⁾ of a repeated failure
    assert B.mean() == pytest.approx(1.0)  # a standardised patch: white level 1, beside the "1 +"
    target = np.real(np.fft.ifft2(train.target_spectrum(f.pattern, B)))
    assert np.abs(f.template - target).max() < 0.02 * np.abs(target).max()
    # Successes move H towards the current target but leave W alone.
    W = f.noise.copy()
    train.update(f, b, False, k)
    assert np.array_equal(f.noise, W)


def test_update_rejects_bad_input():
    f = design.design()
    with pytest.raises(ValueError, match="rate k"):
        train.update(f, np.zeros(f.shape), True, 0.0)
    with pytest.raises(ValueError, match="patch"):
        train.update(f, np.zeros((3, 3)), True, 0.1)


def test_train_cli_tiny(tmp_path):
    out = tmp_path / "tr"
    r = subprocess.run([sys.executable, "-m", "holdsite", "train", "--part", "connecting_rod", "--loads", "1",
                        "--per-bin", "3", "--seed", "11", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for name in ("filter_load0.json", "filter_load1.json", "filter.json", "training.png", "filter.png"):
        assert (out / name).exists(), name
    f = design.load_filter(out / "filter.json")
    load = f.training["loads"][0]
    assert f.training["iterations"] == load["attempts"] >= 1
    impractical = sum(load["outcomes"][n] for n in ("empty", "no_contact", "overload"))
    assert f.training["failures"] <= impractical
    if f.training["failures"]:
        assert np.any(f.noise > 0)
        assert not np.allclose(f.template, design.design().template)
    # Continuing from it continues the record.
    r = subprocess.run([sys.executable, "-m", "holdsite", "train", "--part", "connecting_rod", "--loads", "1",
                        "--per-bin", "2", "--seed", "12", "--initial", str(out / "filter.json"), "--out", str(tmp_path / "tr2")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    g = design.load_filter(tmp_path / "tr2" / "filter.json")
    assert g.training["seeds"] == [11, 12]
    assert g.training["iterations"] == f.training["iterations"] + g.training["loads"][1]["attempts"]
    r = subprocess.run([sys.executable, "-m", "holdsite", "train", "--part", "yoke", "--initial", str(out / "filter.json"),
                        "--out", str(tmp_path / "tr3")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "connecting_rod" in r.stderr


def test_design_and_detect_cli(tmp_path):
    out = tmp_path / "rod.json"
    r = subprocess.run([sys.executable, "-m", "holdsite", "design-filter", "--part", "connecting_rod", "--out", str(out),
                        "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert (d["W"], d["Lm"], d["Lp"]) == (7, 5, 7) and (tmp_path / "rod.png").exists()
    img = tmp_path / "bin.png"
    holdsite.write_image(str(img), Cell(seed=4, parts={"A": {"connecting_rod": 10}}).render("A"))
    r = subprocess.run([sys.executable, "-m", "holdsite", "detect", str(img), "--filter", str(out), "--json",
                        "--overlay", str(tmp_path / "ov.png")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    hs = res["holdsites"]
    assert len(hs) >= 2 and all("score" in h and "pj_rank" in h for h in hs)
    assert [h["score"] for h in hs] == sorted((h["score"] for h in hs), reverse=True)
    r = subprocess.run([sys.executable, "-m", "holdsite", "detect", str(img), "--filter", str(tmp_path / "none.json")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "none.json" in r.stderr
    r = subprocess.run([sys.executable, "-m", "holdsite", "design-filter", "--part", "bolt", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "bolt" in r.stderr


@on_the_bus
def test_daemon_loads_the_filter_and_refuses_a_bad_one(tmp_path):
    import shutil

    exe = shutil.which("holdsited") or str(__import__("pathlib").Path(sys.executable).parent / "holdsited")
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[rescore]\nfilter = "{tmp_path}/gone.json"\n')
    r = subprocess.run([exe, "--config", str(bad)], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "gone.json" in r.stderr and "[rescore] filter" in r.stderr
    if not udp_works():
        pytest.skip(NO_MULTICAST)
    path = tmp_path / "rod.json"
    design.save_filter(design.design(), path, png=False)
    cfg = tmp_path / "cell.toml"
    cfg.write_text(f'[rescore]\nfilter = "{path}"\ncandidates = 8\n')
    runs = {}
    for mode in ("inproc", "proc"):
        args = [sys.executable, "-m", "holdsite", "run", "--parts", "connecting_rod:2", "--seed", "2", "--config", str(cfg),
                "--out", str(tmp_path / mode), "--quiet"] + (["--processes"] if mode == "proc" else [])
        r = subprocess.run(args, capture_output=True, text=True, timeout=240)
        assert r.returncode in (0, 3), r.stderr
        runs[mode] = json.loads((tmp_path / mode / "summary.json").read_text())
    assert runs["proc"]["attempts"] >= 1
    for k in set(runs["inproc"]) - {"mode", "wall_seconds", "real_time_factor", "overlays"}:
        assert runs["proc"][k] == runs["inproc"][k], k


def test_auc_is_the_mann_whitney_statistic():
    assert train.auc([3, 4], [1, 2]) == 1.0
    assert train.auc([1], [2]) == 0.0
    assert train.auc([1, 2], [2]) == pytest.approx(0.25)  # one loss, one tie
    assert train.auc([], [1]) is None
    rng = np.random.default_rng(2)
    a, b = rng.normal(1, 1, 30), rng.normal(0, 1, 40)
    brute = np.mean([1.0 if x > y else 0.5 if x == y else 0.0 for x in a for y in b])
    assert train.auc(a, b) == pytest.approx(brute)


def test_compare_filters_cli_writes_the_docs_section(tmp_path):
    path = tmp_path / "rod.json"
    design.save_filter(design.design(), path, png=False)
    docs = tmp_path / "results.md"
    docs.write_text("# Results\n\nkeep me\n")
    win = tmp_path / "win.toml"
    win.write_text("[detector]\nW = 7\nLm = 5\nLp = 7\n")
    r = subprocess.run([sys.executable, "-m", "holdsite", "compare-filters", "--part", "connecting_rod", "--filters",
                        f"designed={path}", "--configs", f"w757={win}", "--seeds", "11", "--per-bin", "2", "--out",
                        str(tmp_path / "cmp"), "--separation-seeds", "12", "--docs", str(docs)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    text = docs.read_text()
    assert "keep me" in text and "<!-- BEGIN learning-connecting_rod -->" in text
    assert "| connecting_rod | pj |" in text and "| connecting_rod | designed |" in text
    assert "| connecting_rod | w757 |" in text and f"--configs w757={win}" in text
    assert "--per-bin 2" in text and "--separation-seeds 12" in text and "AUC" in text
    for arm in ("pj", "designed"):
        s = json.loads((tmp_path / "cmp" / "connecting_rod" / arm / "seed_11.json").read_text())
        assert s["attempts"] == sum(s["outcomes"].values())
    r = subprocess.run([sys.executable, "-m", "holdsite", "compare-filters", "--filters", "x=" + str(tmp_path / "no.json")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no.json" in r.stderr
    win.write_text("[detector]\nWidth = 7\n")
    r = subprocess.run([sys.executable, "-m", "holdsite", "compare-filters", "--configs", f"x={win}"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "win.toml" in r.stderr and "Width" in r.stderr and "compare-filters" in r.stderr


def test_replay_reproduces_a_rescored_session(tmp_path):
    from holdsite.replay import replay

    path = tmp_path / "rod.json"
    design.save_filter(design.design(), path, png=False)
    cfg = tmp_path / "cell.toml"
    cfg.write_text(f'[rescore]\nfilter = "{path}"\ncandidates = 7\n')
    log = tmp_path / "s.lcmlog"
    s = Session(seed=6, parts={"connecting_rod": 3}, config=cfg.read_text(), log=str(log))
    for _ in range(3):
        if not s.run_cycle():
            break
    s.close_log()
    r = replay(log, cfg)
    assert r["analyses"] >= 2 and r["reproduced"] == r["analyses"] - r["missing_frame"], r["mismatches"]
    assert r["reproduced"] >= 2
    # Without the [rescore] table the order differs somewhere: the replay notices.
    plain = tmp_path / "plain.toml"
    plain.write_text("[detector]\nS = 7\n")
    assert replay(log, plain)["mismatch_count"] > 0


def test_designed_filter_prefers_an_isolated_section_on_synthetic_sites():
    f = design.design()
    imgs = train.probes(f)
    c = next(iter(imgs.values())).shape[1] // 2
    s = {k: design.score_patch(design.sample_patch(v, c, c, 0.0, f.shape), f.template, "ncc") for k, v in imgs.items()}
    assert s["isolated section"] == pytest.approx(1.0, abs=1e-6)  # h⁽⁰⁾ differs from P only at DC
    assert s["neighbour beside it"] < 0.8 and s["three times as wide"] < 0.8 and s["step edge"] < 0.2
    assert "| isolated section | 1.00 |" in train.probe_table({"designed": f})
