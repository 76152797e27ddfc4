"""`holdsite campaign`: seeded sessions, saved as they end, resumed without redoing, Table II out."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell

from holdsite import campaign, cli  # noqa: E402

BIN = Path(sys.executable).parent


def test_small_campaign_is_saved_resumed_and_documented(tmp_path):
    out, docs = tmp_path / "camp", tmp_path / "results.md"
    cfg = tmp_path / "short.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 60.0\n")
    args = ["campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "2", "--per-bin", "2", "--jobs", "1",
            "--config", cfg, "--out", out, "--docs", docs]
    p = subprocess.run([str(BIN / "holdsite"), *map(str, args), "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    (row,) = json.loads(p.stdout)
    saved = out / "connecting_rod" / "designed" / "seed_1000.json"
    s = json.loads(saved.read_text())
    assert row["loads"] == 2 and row["parts_loaded"] == 4 and s["seed"] == 1000
    assert 0.0 <= row["p1"] <= 1.0 and row["p2_predicted"] == pytest.approx(row["p1"] - row["p1"] ** 2)
    text = docs.read_text()
    assert "<!-- BEGIN campaign -->" in text and "| connecting_rod | designed |" in text and "--arms designed" in text and "0.57" in text
    # Resumed: the finished session is read back, not run again.
    mtime = saved.stat().st_mtime_ns
    p = subprocess.run([str(BIN / "holdsite"), *map(str, args), "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and saved.stat().st_mtime_ns == mtime
    assert json.loads(p.stdout) == [row]
    # A session saved by another build is not taken for this one's: it is run again.
    saved.write_text(json.dumps(dict(s, build="another", p1=-1.0)))
    p = subprocess.run([str(BIN / "holdsite"), *map(str, args), "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "another build" in p.stderr
    (again,) = json.loads(p.stdout)
    assert {k: v for k, v in again.items() if k != "wall_seconds"} == {k: v for k, v in row.items() if k != "wall_seconds"}
    assert json.loads(saved.read_text())["build"] == s["build"] == campaign.build_id()


def test_aggregate_pools_image_cycles():
    runs = [dict(image_cycles=10, p1=0.5, p2=0.2, p3=0.1, not_removed=0.2, attempts=17, parts_loaded=40, parts_removed=8,
                 parts_left=0, parts_fallen=1, double_picks=0, sim_seconds=100.0, leftovers=[]),
            dict(image_cycles=30, p1=0.3, p2=0.1, p3=0.1, not_removed=0.5, attempts=60, parts_loaded=40, parts_removed=15,
                 parts_left=2, parts_fallen=0, double_picks=1, sim_seconds=300.0,
                 leftovers=[dict(id=3, bin="A", type="connecting_rod", beyond_floor_m=0.004, why="on a wall, out of the camera's view"),
                            dict(id=7, bin="B", type="connecting_rod", beyond_floor_m=-0.05, why="in view, in the open")])]
    a = campaign.aggregate(runs)
    assert a["left_out_of_view"] == 1 and "| 2 (1) |" in campaign.table([dict(a, part="connecting_rod", method="pj")])
    assert a["image_cycles"] == 40 and a["p1"] == pytest.approx((5 + 9) / 40)
    assert a["within_three"] == pytest.approx((5 + 2 + 1 + 9 + 3 + 3) / 40)
    assert a["parts_per_hour"] == pytest.approx(23 / 400 * 3600) and a["parts_left"] == 2
    # A session recorded before leftovers were: unknown, not zero.
    b = campaign.aggregate([runs[0], {k: v for k, v in runs[1].items() if k != "leftovers"}])
    assert b["left_out_of_view"] is None and "| 2 |" in campaign.table([dict(b, part="connecting_rod", method="pj")])
    # The camera that sees the walls: a part on a wall is left in view.
    seen = dict(runs[1], leftovers=[dict(runs[1]["leftovers"][0], in_view=True, why="on a wall, in view"),
                                    dict(runs[1]["leftovers"][1], in_view=True)])
    assert campaign.aggregate([runs[0], seen])["left_out_of_view"] == 0


@pytest.mark.parametrize("argv, words", [
    (["--parts", "sprocket"], "unknown sprocket"),
    (["--methods", "random"], "unknown random"),
    (["--loads", "3"], "even number"),
])
def test_bad_arguments(argv, words, capsys):
    assert cli.main(["campaign", *argv, "--no-docs"]) == 2
    assert words in capsys.readouterr().err


def test_aggregate_and_table_give_the_causes_of_falls():
    causes = {k: 0 for k in campaign.FALL_CAUSES}
    runs = [dict(image_cycles=10, p1=0.5, p2=0.2, p3=0.1, not_removed=0.2, attempts=17, parts_loaded=40, parts_removed=8,
                 parts_left=0, parts_fallen=3, double_picks=0, sim_seconds=100.0,
                 parts_fallen_by_cause=dict(causes, off_site=2, knocked_on_descent=1)),
            dict(image_cycles=10, p1=0.5, p2=0.2, p3=0.1, not_removed=0.2, attempts=17, parts_loaded=40, parts_removed=8,
                 parts_left=0, parts_fallen=1, double_picks=0, sim_seconds=100.0,
                 parts_fallen_by_cause=dict(causes, off_site=1))]
    a = campaign.aggregate(runs)
    assert a["parts_fallen_by_cause"] == dict(causes, off_site=3, knocked_on_descent=1)
    row = campaign.table([dict(a, part="connecting_rod", method="pj")]).splitlines()[2]
    assert "| 4 | 3 off_site, 1 knocked_on_descent |" in row
    # Every session must say: one recorded before the causes were makes the pooled causes unknown.
    b = campaign.aggregate([runs[0], {k: v for k, v in runs[1].items() if k != "parts_fallen_by_cause"}])
    assert b["parts_fallen_by_cause"] is None and "| 4 | ? |" in campaign.table([dict(b, part="connecting_rod", method="pj")])


def test_a_mixed_bin_is_a_row_of_its_own_with_both_types_in_each_bin(tmp_path):
    out, docs = tmp_path / "camp", tmp_path / "results.md"
    cfg = tmp_path / "short.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 60.0\n")
    args = [str(BIN / "holdsite"), "campaign", "--mix", "connecting_rod:1,yoke:1", "--methods", "pj", "--arms", "designed",
            "--loads", "2", "--jobs", "1", "--config", str(cfg), "--out", str(out), "--docs", str(docs), "--json",
            "--allow-stopped"]
    p = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    (row,) = json.loads(p.stdout)
    assert row["part"] == "mix-connecting_rod1-yoke1" and row["parts_loaded"] == 4   # 2 bins x (1 rod + 1 yoke)
    s = json.loads((out / "mix-connecting_rod1-yoke1" / "designed" / "seed_1000.json").read_text())
    assert s["parts_loaded"] == 4
    assert "--mix connecting_rod:1,yoke:1" in docs.read_text()
    # The mix takes the yokes' settings (the taller pile), and the controller is told both types.
    spec = campaign.session_spec(campaign.parse_mix("connecting_rod:1,yoke:1"), "pj", 1000, 20, "", "designed")
    assert "approach_z = 0.32" in spec.config and spec.parts == {"connecting_rod": 1, "yoke": 1}


@pytest.mark.parametrize("mix, said", [("connecting_rod:10", "at least two part types"), ("rod:3,yoke:2", "unknown part type"),
                                       ("connecting_rod:x,yoke:1", "not an integer"), ("connecting_rod:0,yoke:5", "at least two")])
def test_a_bad_mix_is_refused_naming_the_option(mix, said):
    with pytest.raises(ValueError, match="--mix") as e:
        campaign.parse_mix(mix)
    assert said in str(e.value)


def test_the_graspability_peer_runs_as_a_node_on_the_depth_camera_only():
    from holdsite import _core

    spec = campaign.session_spec("connecting_rod", "graspability", 5, 20, "", camera="depth")
    assert spec.node == "holdsite.graspability:detect" and spec.node_clock == "cpu"
    assert spec.cell_params["camera.kind"] == "depth" and spec.name == "connecting_rod/graspability-depth/seed_5"
    assert 'source = "external"' in spec.config and spec.label["method"] == "graspability-depth"
    _core.check_controller_config(spec.config, "spec")
    assert campaign.applies("graspability", None, "depth") and not campaign.applies("graspability", None, "intensity")
    assert "depth" in campaign.refusal("graspability", None, "intensity")
    assert "intensity" in campaign.refusal("brightest", None, "depth") and campaign.refusal("pj", "designed", "depth") is None
    assert campaign.default_camera("graspability") == "depth" and campaign.default_camera("pj") == "intensity"


def test_vision_time_per_image_is_the_nodes_for_a_node_and_the_charged_time_otherwise():
    base = dict(image_cycles=10, p1=0.5, p2=0.2, p3=0.1, not_removed=0.2, attempts=17, parts_loaded=40, parts_removed=8,
                parts_left=0, parts_fallen=0, double_picks=0, sim_seconds=100.0)
    inner = campaign.aggregate([dict(base, vision_seconds=0.004, images=20), dict(base, vision_seconds=0.006, images=30)])
    assert inner["vision_ms_per_image"] == pytest.approx(0.2) and inner["vision_time_source"] == "controller (charged)"
    ext = [dict(base, vision_seconds=9.0, images=20, external={"frames": 20, "compute_seconds": 2.0, "clock": "cpu"}),
           dict(base, vision_seconds=9.0, images=30, external={"frames": 30, "compute_seconds": 3.0, "clock": "cpu"})]
    a = campaign.aggregate(ext)
    assert a["vision_ms_per_image"] == pytest.approx(100.0) and a["vision_time_source"] == "node (cpu clock)"
    rows = campaign.table([dict(a, part="connecting_rod", method="graspability-depth"),
                           {"part": "connecting_rod", "method": "graspability", "refused": "graspability reads the depth camera's frames"}])
    head, _, run, refused = rows.splitlines()[:4]
    assert "vision ms/image" in head and "| 100 |" in run
    assert refused.startswith("| connecting_rod | graspability | refused: graspability reads the depth camera's frames |")
    assert refused.count("|") == head.count("|")


def test_one_table_of_methods_and_cameras_with_the_refused_combinations_said(tmp_path):
    out = tmp_path / "camp"
    cfg = tmp_path / "short.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 40.0\n")
    args = [str(BIN / "holdsite"), "campaign", "--parts", "connecting_rod", "--per-bin", "1", "--loads", "2", "--jobs", "1",
            "--config", str(cfg), "--out", str(out), "--no-docs", "--allow-stopped"]
    p = subprocess.run([*args, "--methods", "graspability,blind", "--camera", "intensity,depth", "--json"],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    rows = {r["method"]: r for r in json.loads(p.stdout)}
    assert list(rows) == ["graspability", "blind", "graspability-depth", "blind-depth"]  # by camera, then as named
    assert "refused" in rows["graspability"] and "refused" in rows["blind-depth"]
    g, b = rows["graspability-depth"], rows["blind"]
    assert g["vision_time_source"] == "node (cpu clock)" and g["vision_ms_per_image"] > 0
    assert b["vision_time_source"] == "controller (charged)" and b["vision_ms_per_image"] >= 0
    s = json.loads((out / "connecting_rod" / "graspability-depth" / "seed_1000.json").read_text())
    assert s["external"]["node"] == "holdsite.graspability:detect" and s["external"]["frames"] >= 1
    assert g["vision_ms_per_image"] == pytest.approx(s["external"]["compute_seconds"] / s["external"]["frames"] * 1e3)
    # Named alone, the peer takes its own camera (the saved session is read back, not run again).
    p = subprocess.run([*args, "--methods", "graspability"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "| connecting_rod | graspability-depth |" in p.stdout and "refused" not in p.stdout
