"""vacerl-aggregate: the table from finished runs only, the best in bold, the others named."""

import csv
import json

import pytest
from omegaconf import OmegaConf

from vacerl_rl.aggregate import collect, main, method_label, table


def _run(root, name, method, seed, ret=None, status="finished", extra=None):
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    cfg = {"task": {"id": "FL-4x4", "noisy_tv": False}, "algo": {"n_steps": 256, "num_envs": 1},
           "exploration": {"name": method, **(extra or {})}, "seed": seed}
    OmegaConf.save(OmegaConf.create(cfg), d / ".hydra" / "config.yaml")
    if status != "failed":
        (d / "metrics.csv").write_text("frames,eval_return,eval_success,fps,train_success_episodes\n"
                                       f"512,0.1,0.1,100,0\n1024,{ret or 0.2},{ret or 0.2},100,1\n")
    if status == "finished":
        (d / "summary.json").write_text(json.dumps({"eval_return": ret, "frames": 1024}))
    if status == "unfinished":
        (d / "checkpoint.pt").write_bytes(b"")


def test_table_means_finished_seeds_only_and_names_the_rest(tmp_path):
    mr = tmp_path / "mr"
    _run(mr, "0_none_s0", "none", 0, 0.5)
    _run(mr, "1_none_s1", "none", 1, 0.7)
    _run(mr, "2_count_s0", "count", 0, 0.9)
    _run(mr, "3_count_s1", "count", 1, None, status="unfinished")  # never averaged as finished
    _run(mr, "4_vacerl_s0", "vacerl", 0, None, status="failed",
         extra={"scale": 0.1, "once_per_episode": True, "episode_cap": 0.9})
    runs = collect([mr])
    assert sorted(r.status for r in runs) == ["failed", "finished", "finished", "finished", "unfinished"]
    assert {r.seed: r.summary.get("eval_return") for r in runs if r.method == "none"} == {0: 0.5, 1: 0.7}
    methods, rows = table(runs)
    assert methods == ["none", "count", "vacerl"]
    (row, cells), = rows
    assert row == "FL-4x4, n_steps 256"
    assert cells == ["60 ± 14 (2)", "**90 ± 0 (1)**", "–"]
    assert main([str(mr), "--out", str(tmp_path / "agg"), "--expected-seeds", "0", "1"]) == 0
    md = (tmp_path / "agg.md").read_text()
    assert "unfinished: FL-4x4, n_steps 256, count, seed 1" in md and "failed: FL-4x4, n_steps 256, vacerl, seed 0" in md
    assert "missing: FL-4x4, n_steps 256, vacerl, seed 1" in md
    with open(tmp_path / "agg.csv") as f:
        assert list(csv.reader(f))[1] == ["FL-4x4, n_steps 256", "60 ± 14 (2)", "90 ± 0 (1)", "–"]
    assert (tmp_path / "agg_curves.png").stat().st_size > 1000


def test_vacerl_variants_get_columns_of_their_own():
    base = {"name": "vacerl", "scale": 0.1, "once_per_episode": True, "episode_cap": 0.9, "count_term": True}
    label = lambda **kw: method_label(OmegaConf.create({"exploration": {**base, **kw}}))  # noqa: E731
    assert label() == "vacerl"
    assert label(scale=1.0, once_per_episode=False, episode_cap=None) == "vacerl_paper"
    assert label(episode_cap=None) == "vacerl×0.1 1/ep"
    assert label(count_term=False) == "vacerl×0.1 1/ep cap0.9 no count"
    old = OmegaConf.create({"exploration": {"name": "vacerl"}, "causal": {"bonus_scale": 0.1, "once_per_episode": True}})
    assert method_label(old) == "vacerl×0.1 1/ep"  # a run made before the reward keys moved
    head = lambda name, value: method_label(OmegaConf.create(  # noqa: E731
        {"exploration": {"name": name}, "schedule": {"random_head": value}}))
    assert (head("none", True), head("none", None), head("attention", False)) == ("none +head", "none", "attention -head")


def test_no_runs_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such directory"):
        collect([tmp_path / "nowhere"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no run directory"):
        main([str(tmp_path / "empty"), "--out", str(tmp_path / "x")])
