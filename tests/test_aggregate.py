"""vacerl-aggregate: the table from finished runs only, the best in bold, the others named."""

import csv
import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from vacerl_rl.aggregate import collect, main, method_label, row_label, table, tree_heights


def _run(root, name, method, seed, ret=None, status="finished", extra=None, task="FL-4x4", both=None):
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    cfg = {"task": {"id": task, "noisy_tv": False}, "algo": {"n_steps": 256, "num_envs": 1},
           "exploration": {"name": method, **(extra or {})}, "seed": seed}
    OmegaConf.save(OmegaConf.create(cfg), d / ".hydra" / "config.yaml")
    if status != "failed":
        (d / "metrics.csv").write_text("frames,eval_return,eval_success,fps,train_success_episodes\n"
                                       f"512,0.1,0.1,100,0\n1024,{ret or 0.2},{ret or 0.2},100,1\n")
    if status == "finished":
        kinds = {} if both is None else {"eval_return_greedy": both[0], "eval_return_stochastic": both[1]}
        (d / "summary.json").write_text(json.dumps({"eval_return": ret, "frames": 1024, **kinds}))
    if status == "unfinished":
        (d / "checkpoint.pt").write_bytes(b"")


def test_table_means_finished_seeds_only_and_names_the_rest(tmp_path):
    mr = tmp_path / "mr"
    _run(mr, "0_none_s0", "none", 0, 0.5)
    _run(mr, "1_none_s1", "none", 1, 0.7)
    _run(mr, "2_count_s0", "count", 0, 0.9)
    _run(mr, "3_count_s1", "count", 1, None, status="unfinished")  # never averaged as finished
    _run(mr, "4_vacerl_s0", "vacerl", 0, None, status="failed",
         extra=VACERL)
    runs = collect([mr])
    assert sorted(r.status for r in runs) == ["failed", "finished", "finished", "finished", "unfinished"]
    assert {r.seed: r.summary.get("eval_return") for r in runs if r.method == "none"} == {0: 0.5, 1: 0.7}
    methods, rows = table(runs, kind="stochastic")  # runs with one evaluation: the configured one
    assert table(runs, kind="greedy")[1][0][1] == ["–", "–", "–"]
    assert methods == ["none", "count", "vacerl"]
    (row, cells), = rows
    assert row == "FL-4x4, n_steps 256"
    assert cells == ["60 [50, 70] · 60 ± 14 (2)", "**90 [90, 90] · 90 ± 0 (1)**", "–"]
    assert main([str(mr), "--out", str(tmp_path / "agg"), "--expected-seeds", "0", "1"]) == 0
    md = (tmp_path / "agg.md").read_text()
    assert "unfinished: FL-4x4, n_steps 256, count, seed 1" in md and "failed: FL-4x4, n_steps 256, vacerl, seed 0" in md
    assert "Commit: the runs' code unrecorded (3 runs); their CPU capability unrecorded (3 runs)" in md
    assert "missing: FL-4x4, n_steps 256, vacerl, seed 1" in md
    with open(tmp_path / "agg.csv") as f:
        lines = list(csv.DictReader(f))
    assert [(r["eval"], r["method"], int(r["n"]), float(r["mean"]), float(r["iqm"])) for r in lines] == [
        ("stochastic", "none", 2, 0.6, 0.6), ("stochastic", "count", 1, 0.9, 0.9)]
    assert (tmp_path / "agg_curves.png").stat().st_size > 1000


def test_run_directories_given_one_by_one_are_counted(tmp_path, caplog):
    _run(tmp_path, "a", "none", 0, 0.5)
    _run(tmp_path, "b", "count", 0, None, status="unfinished")
    with caplog.at_level("INFO", logger="vacerl_rl.aggregate"):
        assert main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "agg")]) == 0
    assert f"{tmp_path / 'a'}: 1 runs (1 finished)" in caplog.text
    assert f"{tmp_path / 'b'}: 1 runs (0 finished)" in caplog.text


def test_vacerl_variants_get_columns_of_their_own():
    base = {"name": "vacerl", "scale": 0.1, "once_per_episode": True, "episode_cap": 0.9, "count_term": True,
            "pre_tree": "count_idle"}
    label = lambda **kw: method_label(OmegaConf.create({"exploration": {**base, **kw}}))  # noqa: E731
    assert label() == "vacerl"
    assert label(pre_tree="count") == "vacerl pre-count"
    assert label(scale=1.0, once_per_episode=False, episode_cap=None, pre_tree="none") == "vacerl_paper"
    assert label(episode_cap=None) == "vacerl×0.1 1/ep"
    assert label(count_term=False) == "vacerl×0.1 1/ep cap0.9 no count"
    assert label(pre_tree="none") == "vacerl pre-none"
    assert label(scale=1.0, once_per_episode=False, episode_cap=None, pre_tree="count") == "vacerl_paper pre-count"
    strat = OmegaConf.create({"exploration": base, "causal": {"scm_stratify": "structural"}})
    assert method_label(strat) == "vacerl strat-structural"
    assert method_label(OmegaConf.create({"exploration": base, "causal": {"scm_stratify": "none"}})) == "vacerl"
    old = OmegaConf.create({"exploration": {"name": "vacerl"}, "causal": {"bonus_scale": 0.1, "once_per_episode": True}})
    assert method_label(old) == "vacerl×0.1 1/ep pre-none"  # a run made before the reward keys moved
    head = lambda name, value: method_label(OmegaConf.create(  # noqa: E731
        {"exploration": {"name": name}, "schedule": {"random_head": value}}))
    assert (head("none", True), head("none", None), head("attention", False)) == ("none +head", "none", "attention -head")


def test_pre_tree_count_and_count_idle_share_a_column_where_they_make_the_same_run(tmp_path):
    """pre_tree=count and count_idle part only where a tree pays nothing after an earlier one paid: a
    run of either whose rounds never did is the default's column; one whose rounds did keeps its own."""
    cfg = lambda pre: OmegaConf.create({"exploration": {"name": "vacerl", **VACERL, "pre_tree": pre}})  # noqa: E731
    assert method_label(cfg("count"), [0, 2, 6, 9]) == "vacerl"
    assert method_label(cfg("count"), [1, 0, 0]) == "vacerl pre-count"
    assert method_label(cfg("count_idle"), [1, 0, 2]) == "vacerl"
    assert method_label(cfg("count"), None) == "vacerl pre-count"  # no rounds.csv: the config's label
    assert method_label(cfg("none"), [0, 2]) == "vacerl pre-none"
    hac = OmegaConf.create({"exploration": {"name": "vacerl", **VACERL, "pre_tree": "count"}, "algo": {"name": "hac"}})
    assert method_label(hac, [1, 0]) == "vacerl"  # HAC takes no intrinsic reward: pre_tree does not apply
    paper = {"name": "vacerl", "scale": 1.0, "once_per_episode": False, "episode_cap": None, "pre_tree": "count"}
    assert method_label(OmegaConf.create({"exploration": paper}), [1, 2]) == "vacerl_paper pre-count"
    (tmp_path / "rounds.csv").write_text("round,frames,height,tree_nodes\n0,100,1,2\n1,200,0,1\n")
    assert tree_heights(tmp_path) == [1, 0] and tree_heights(tmp_path / "nowhere") is None


def test_no_runs_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such directory"):
        collect([tmp_path / "nowhere"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no run directory"):
        main([str(tmp_path / "empty"), "--out", str(tmp_path / "x")])


VACERL = {"scale": 0.1, "once_per_episode": True, "episode_cap": 0.9, "pre_tree": "count_idle"}  # the defaults' keys


def _scores(seed, n, p):
    return list(np.random.default_rng(seed).binomial(50, p, size=n) / 50)


def test_statistics_are_rliables_on_the_same_scores(tmp_path):
    """Per row and over rows, the table's IQM intervals and probabilities of improvement are
    rliable's own functions called on the same scores with the same bootstrap seed."""
    from rliable import library, metrics

    mr = tmp_path / "mr"
    scores = {}
    for t, task in enumerate(["FL-4x4", "MG-1"]):
        for m, p in [("none", 0.3), ("count", 0.5), ("vacerl", 0.8)]:
            n = 5 if (task, m) != ("MG-1", "count") else 4  # rows are cut to their fewest seeds over rows
            scores[(task, m)] = _scores(7 * t + len(m), n, p)
            for seed, v in enumerate(scores[(task, m)]):
                _run(mr, f"{task}_{m}_{seed}", m, seed, v / 2, task=task, extra=VACERL if m == "vacerl" else None,
                     both=(v, v / 2))
    assert main([str(mr), "--reps", "300"]) == 0
    with open(tmp_path / "mr_aggregate.csv") as f:  # --out defaults beside the input directory
        lines = list(csv.DictReader(f))
    got = {(r["row"], r["method"]): r for r in lines if r["eval"] == "greedy"}
    sampled = {(r["row"], r["method"]): r for r in lines if r["eval"] == "stochastic"}
    assert float(sampled[("MG-1, n_steps 256", "vacerl")]["mean"]) == pytest.approx(
        float(got[("MG-1, n_steps 256", "vacerl")]["mean"]) / 2)
    assert (tmp_path / "mr_aggregate_profiles.png").stat().st_size > 1000

    def rl_iqm(a):
        np.random.seed(0)  # rliable's bootstrap draws from numpy's global generator
        point, ci = library.get_interval_estimates({"k": a}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=300)
        return point["k"][0], ci["k"][0, 0], ci["k"][1, 0]

    def rl_poi(a, b):
        np.random.seed(0)
        point, ci = library.get_interval_estimates({"k": [a, b]}, metrics.probability_of_improvement, reps=300)
        return point["k"], *np.asarray(ci["k"]).reshape(2)

    for (task, m), v in scores.items():
        r = got[(f"{task}, n_steps 256", m)]
        a = np.array(v)[:, None]
        assert pytest.approx(rl_iqm(a)) == (float(r["iqm"]), float(r["iqm_low"]), float(r["iqm_high"]))
        assert float(r["std"]) == pytest.approx(np.std(v, ddof=1))
        if m != "vacerl":
            want = rl_poi(np.array(scores[(task, "vacerl")])[:, None], a)
            assert pytest.approx(want) == (float(r["poi"]), float(r["poi_low"]), float(r["poi_high"]))
    over = {m: np.array([scores[("FL-4x4", m)][:4], scores[("MG-1", m)][:4]]).T for m in ("none", "count", "vacerl")}
    r = got[("all rows", "count")]
    assert int(r["n"]) == 4
    assert pytest.approx(rl_iqm(over["count"])) == (float(r["iqm"]), float(r["iqm_low"]), float(r["iqm_high"]))
    assert pytest.approx(rl_poi(over["vacerl"], over["count"])) == (float(r["poi"]), float(r["poi_low"]),
                                                                   float(r["poi_high"]))
    md = (tmp_path / "mr_aggregate.md").read_text()
    assert "| all rows (2 rows × 4 seeds) |" in md
    # VACERL at 0.8 against PPO at 0.3 over 5 seeds: an interval above 0.5
    assert "better" in md.split("| FL-4x4, n_steps 256 |")[-1].splitlines()[0]


def test_a_run_evaluated_only_at_its_end_is_a_point_on_the_curves(tmp_path, monkeypatch):
    from vacerl_rl import aggregate

    mr = tmp_path / "mr"
    _run(mr, "a", "none", 0, 0.5)
    (mr / "a" / "metrics.csv").unlink()  # eval.every=0: the summary only
    drawn = []
    real = aggregate._curve
    monkeypatch.setattr(aggregate, "_curve", lambda r: drawn.append(real(r)) or drawn[-1])
    assert main([str(mr), "--reps", "50"]) == 0
    assert drawn == [[(1024, 0.5)]]


def test_curves_draw_an_unfinished_run_dashed_to_the_frames_it_reached(tmp_path):
    import matplotlib.pyplot as plt

    from vacerl_rl.aggregate import _curves_figure

    _run(tmp_path, "a", "none", 0, 0.5)
    _run(tmp_path, "b", "count", 0, 0.3, status="unfinished")  # evaluated at 512 and 1,024 frames
    fig = _curves_figure(collect([tmp_path]))
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    assert set(lines) == {"PPO (1)", "Count, not finished (1)"}
    dashed = lines["Count, not finished (1)"]
    assert dashed.get_linestyle() == "--" and list(dashed.get_xdata()) == [512, 1024]
    assert list(dashed.get_ydata()) == [0.1, 0.3]
    plt.close(fig)


def test_split_names_a_column_per_value_of_a_swept_key(tmp_path, capsys):
    for s, (m, ret) in enumerate([(20, 0.2), (100, 0.9), (20, 0.4), (100, 0.7)]):
        _run(tmp_path, f"{s}_M{m}", "vacerl", s // 2, ret, extra=VACERL)
        cfg = OmegaConf.load(tmp_path / f"{s}_M{m}" / ".hydra" / "config.yaml")
        cfg.causal = {"M": m}
        OmegaConf.save(cfg, tmp_path / f"{s}_M{m}" / ".hydra" / "config.yaml")
    _run(tmp_path, "att", "attention", 0, 0.1, extra={"count_term": False})
    runs = collect([tmp_path], split=("causal.M",))
    assert sorted({r.method for r in runs}) == ["attention no count", "vacerl M=100", "vacerl M=20"]
    methods, rows = table(runs, kind="stochastic")
    assert methods == ["attention no count", "vacerl M=20", "vacerl M=100"]  # numbers in order of value
    assert rows[0][1][1:] == ["30 [20, 40] · 30 ± 14 (2)", "**80 [70, 90] · 80 ± 14 (2)**"]
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--out", str(tmp_path / "agg"), "--split", "causal.N"])
    assert "split key 'causal.N': no run's .hydra/config.yaml has it" in capsys.readouterr().err
    assert not (tmp_path / "agg.md").exists()  # nothing written


def _evaluated(root, name, method, seed, greedy, sampled):
    """A finished run whose metrics.csv holds one evaluation per pair of ``greedy`` and ``sampled``."""
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    cfg = {"task": {"id": "MG-1", "noisy_tv": False}, "algo": {"n_steps": 128, "num_envs": 16},
           "exploration": {"name": method}, "seed": seed}
    OmegaConf.save(OmegaConf.create(cfg), d / ".hydra" / "config.yaml")
    lines = ["frames,eval_return,eval_return_greedy,eval_return_stochastic"]
    lines += [f"{1000 * (i + 1)},{s},{g},{s}" for i, (g, s) in enumerate(zip(greedy, sampled))]
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    (d / "summary.json").write_text(json.dumps({"eval_return": sampled[-1], "eval_return_greedy": greedy[-1],
                                                "eval_return_stochastic": sampled[-1], "frames": 1000 * len(greedy)}))


@pytest.mark.parametrize("score, greedy, sampled", [
    ("final", 0.8, 1.0), ("mean", (1.0 + 0.0 + 0.5 + 0.8) / 4, (1.0 + 0.6 + 1.0 + 1.0) / 4),
    ("last2", (0.5 + 0.8) / 2, 1.0), ("last9", (1.0 + 0.0 + 0.5 + 0.8) / 4, 0.9)])
def test_score_averages_the_runs_last_evaluations(tmp_path, score, greedy, sampled):
    _evaluated(tmp_path, "r", "none", 0, [1.0, 0.0, 0.5, 0.8], [1.0, 0.6, 1.0, 1.0])
    (run,) = collect([tmp_path], score=score)
    assert run.returns == pytest.approx({"greedy": greedy, "stochastic": sampled})
    assert main([str(tmp_path), "--out", str(tmp_path / "agg"), "--score", score]) == 0
    md = (tmp_path / "agg.md").read_text()
    assert ("Final evaluation return" if score == "final" else "Mean evaluation return") in md.splitlines()[0]
    assert (f"--score {score}" in md) is (score != "final")


@pytest.mark.parametrize("bad", ["last0", "best", "last", "mean3"])
def test_an_unknown_score_is_one_line_and_writes_nothing(tmp_path, capsys, bad):
    _evaluated(tmp_path, "r", "none", 0, [1.0], [1.0])
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--out", str(tmp_path / "agg"), "--score", bad])
    assert f"score {bad!r}: expected final, mean or lastN with N >= 1 (e.g. last3)" in capsys.readouterr().err
    assert not list(tmp_path.glob("agg*"))


def test_a_ppo_setting_off_sb3s_defaults_is_a_row_of_its_own():
    base = {"task": {"id": "MG-1"}, "algo": {"n_steps": 2048, "num_envs": 1}}
    row = lambda **algo: row_label(OmegaConf.create({**base, "algo": {**base["algo"], **algo}}))  # noqa: E731
    assert row() == row(target_kl=None, normalize_advantage=True) == "MG-1, n_steps 2048"
    assert row(target_kl=0.02) == "MG-1, n_steps 2048, target_kl 0.02"
    assert row(normalize_advantage=False) == "MG-1, n_steps 2048, advantages unnormalised"


def test_per_run_lists_each_run_with_its_final_values_and_commit(tmp_path):
    _evaluated(tmp_path / "mr", "none_s0", "none", 0, [1.0, 0.0, 0.5, 0.8], [1.0, 0.6, 1.0, 0.9])
    s = tmp_path / "mr" / "none_s0" / "summary.json"
    s.write_text(json.dumps({**json.loads(s.read_text()), "wall_s": 1500.0, "commit": "abc1234", "rounds": 2}))
    _run(tmp_path / "mr", "count_s1", "count", 1, status="unfinished")
    assert main([str(tmp_path / "mr"), "--out", str(tmp_path / "agg"), "--per-run"]) == 0
    md = (tmp_path / "agg.md").read_text()
    assert "## Each run" in md and "--per-run" in md
    assert "| MG-1, n_steps 128 × 16 envs | PPO | 0 | finished | 4,000 | 80 · 90 | – | 2 | 25 | abc1234 |" in md
    assert "| FL-4x4, n_steps 256 | Count | 1 | unfinished | 1,024 | – · – | 1 | – | – | – |" in md
    assert main([str(tmp_path / "mr"), "--out", str(tmp_path / "agg2")]) == 0
    assert "## Each run" not in (tmp_path / "agg2.md").read_text()
    assert main([str(tmp_path / "mr"), "--out", str(tmp_path / "agg3"), "--per-run", "--score", "mean"]) == 0
    assert "| PPO | 0 | finished | 4,000 | 80 · 90 |" in (tmp_path / "agg3.md").read_text()  # still the final one
