"""``hetnav eval episodes``'s figures and its per-episode table, from hand-made results."""

from hetnav.episode_eval import summarise
from hetnav.worldgen.spec import Obstacle

LOW = Obstacle("low", 2.0, 0.0, 0.0, 0.5, 0.5, 0.12).to_dict()
BOX = Obstacle("box", 3.0, 0.0, 0.0, 0.5, 0.5, 0.8).to_dict()


def _ob(index, spec, err=None):
    return {
        "index": index,
        "kind": spec["kind"],
        "spec": spec,
        "in_band": True,
        "detected": err is not None,
        "localization_error_m": err,
    }


def _r(config, seed, outcome, cause=None, collided_with=None, errs=(None, None)):
    ok = outcome == "success"
    return {
        "config": config,
        "world": "corridor-1",
        "seed": seed,
        "success": ok,
        "collision": outcome == "collision",
        "collided_with": collided_with,
        "outcome": outcome,
        "cause": cause,
        "spl": 0.9 if ok else 0.0,
        "barn_score": 0.5 if ok else 0.0,
        "obstacles": [_ob(3, LOW, errs[0]), _ob(4, BOX, errs[1])],
    }


def test_the_figures_and_one_table_row_per_episode():
    results = [
        _r("lidar", 0, "collision", "perception_miss", collided_with=3, errs=(None, 0.1)),
        _r("lidar", 1, "collision", "control", collided_with=-1),
        _r("fusion", 0, "success", errs=(0.05, 0.02)),
        _r("fusion", 1, "no_path", "planning", errs=(0.04, 0.03)),
    ]
    res = summarise(results, ("lidar", "fusion"))
    f = res.figures
    assert f["success_rate_lidar"] == 0.0 and f["success_rate_fusion"] == 0.5
    assert f["band_collisions_lidar"] == 1  # the wall does not count
    assert f["out_of_plane_episodes_fusion"] == 2 and f["out_of_plane_fail_rate_fusion"] == 0.5
    (table,) = res.sections
    lines = table.splitlines()
    assert "| world | seed | new obstacles | lidar | fusion |" in lines
    row0 = next(ln for ln in lines if ln.startswith("| corridor-1 | 0 |"))
    # the low obstacle is marked as missed by the LiDAR plane, the box is not
    assert "low #3*, box #4 |" in row0
    assert "collision (perception_miss), hit new low #3 | success |" in row0
    row1 = next(ln for ln in lines if ln.startswith("| corridor-1 | 1 |"))
    assert row1.endswith("collision (control), hit a wall | no_path (planning) |")
    assert f["no_path_open_fusion"] == 0  # a result without ground_truth_route_m


def test_a_no_path_the_world_leaves_open_is_told_apart():
    closed = {**_r("fusion", 0, "no_path", "planning"), "ground_truth_route_m": float("nan")}
    open_ = {
        **_r("fusion", 1, "no_path", "planning"),
        "ground_truth_route_m": 12.5,
        "ground_truth_route_spare_m": 0.1,
        "world_route_spare_m": 0.25,
    }
    res = summarise([closed, open_], ("fusion",))
    assert res.figures["no_path_open_fusion"] == 1
    lines = res.sections[0].splitlines()
    assert next(ln for ln in lines if "| 0 |" in ln).endswith("| no_path (planning) |")
    row1 = next(ln for ln in lines if "| 1 |" in ln)
    assert row1.endswith("no_path (planning), route open (0.10 m spare, 0.25 m without it) |")
    row = next(r for r in res.rows if r.name.startswith("no path, the world open"))
    assert row.value == 1 and "of 2 no_path episodes" in row.note


def test_the_table_reaches_the_written_file(tmp_path):
    from hetnav.bench.common import emit

    res = summarise([_r("fusion", 0, "success")], ("fusion",))
    md = emit(res, json_path=None, out_dir=tmp_path, command="eval")
    assert "## Episodes" in md.read_text()


def test_first_numbers_the_episodes_on(monkeypatch):
    from pathlib import Path

    import hetnav.episode_eval as ev

    monkeypatch.setattr(ev, "_worker", lambda task: {"world": task[0], "seed": task[2]})
    worlds = [Path("a.json"), Path("b.json"), Path("c.json")]
    got = ev.run_matrix(worlds, ("fusion",), 4, {}, first=40, progress=False)
    # episode k: world k mod 3, seed k; the same episodes as 40-43 of a longer run
    assert [(r["world"], r["seed"]) for r in got] == [
        ("b.json", 40),
        ("c.json", 41),
        ("a.json", 42),
        ("b.json", 43),
    ]
    assert got == ev.run_matrix(worlds, ("fusion",), 44, {}, progress=False)[40:]
