import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError, ValidationError

from vacerl_rl.loop import code_commit
from vacerl_rl.train import CONF_DIR

ENV = {**os.environ, "HYDRA_FULL_ERROR": "1"}


def _train(args, cwd, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "vacerl_rl.train", *args], cwd=cwd, env=env or ENV,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("task,extra", [("FL-4x4", []), ("MG-2", ["algo.n_steps=128"]),
                                        ("MH-1", ["algo.n_steps=128"])])
def test_cli_smoke(tmp_path, task, extra):
    out = tmp_path / "run"
    r = _train([f"task={task}", "frames=256", "eval.episodes=2", "logger.progress=false",
                f"hydra.run.dir={out}", *extra], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["task"] == task and s["frames"] >= 256 and 0.0 <= s["eval_success"] <= 1.0
    assert {"eval_return", "eval_success", "frames", "wall_s", "fps", "seed", "exploration"} <= set(s)
    assert s["algo"] == "ppo_small"  # the preset the run was composed with (conf/config.yaml's default)
    assert s["commit"] == code_commit()  # the code that made the numbers
    assert s["cpu_capability"] == torch.backends.cpu.get_cpu_capability()  # and the kernels it ran
    assert (out / ".hydra" / "config.yaml").exists()
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["frames", "episodes", "eval_return", "eval_success", "fps"]


def test_cli_smoke_of_the_mg4_preset(tmp_path):
    """The MG-4 row (50M frames on a cluster) for 1,024 frames: its preset composes with the paper's
    appendix settings, builds the three-room env and runs VACERL's head and one round (no success
    yet, so the round says so and the run goes on)."""
    out = tmp_path / "run"
    r = _train(["experiment=table1/mg4", "exploration=vacerl", "frames=1024", "algo.n_steps=256",
                "schedule.head_frames=512", "eval.episodes=1", "task.max_steps=300", "logger.progress=false",
                f"hydra.run.dir={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["task"] == "MG-4" and s["frames"] == 1024 and s["rounds"] == 1
    cfg = (out / ".hydra" / "config.yaml").read_text()
    assert "M: 110" in cfg and "rebuild_every: 10000000" in cfg
    assert "no successful episode yet" in (out / "train.log").read_text()


def test_cli_stopped_run_exits_cleanly_and_resumes(tmp_path):
    out = tmp_path / "run"
    base = ["task=FL-4x4", "exploration=none", "algo.n_steps=128", "frames=512", "eval.episodes=2",
            "logger.progress=false"]
    r = _train([*base, "stop_after_frames=256", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "checkpoint.pt").exists() and not (out / "summary.json").exists()
    log_before = (out / "train.log").read_text()
    r = _train([f"resume={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((out / "summary.json").read_text())["frames"] == 512
    # the resumed run logs into its own directory, after the first part's log; no second run dir
    log = (out / "train.log").read_text()
    assert log.startswith(log_before) and "resumed" in log[len(log_before):]
    assert not (tmp_path / "outputs").exists()
    assert (out / ".hydra" / "resume" / "overrides.yaml").exists()  # the run's own .hydra/ kept as it was
    # resuming it again: finished, said so, nothing rewritten
    before = (out / "summary.json").stat().st_mtime_ns
    r = _train([f"resume={out}"], cwd=tmp_path)
    assert r.returncode == 0 and "this run finished" in r.stderr + r.stdout
    assert (out / "summary.json").stat().st_mtime_ns == before


def test_cli_resume_of_a_missing_directory_creates_nothing(tmp_path):
    r = _train([f"resume={tmp_path / 'nowhere'}"], cwd=tmp_path, env={k: v for k, v in ENV.items() if k != "HYDRA_FULL_ERROR"})
    assert r.returncode != 0 and "no such run directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr  # one line, no traceback
    assert not (tmp_path / "nowhere").exists() and not (tmp_path / "outputs").exists()


@pytest.mark.parametrize("args,name", [(["frames=0"], "frames=0"),
                                       (["algo=ppo", "task=FetchReach"], "algo=ppo does not run task 'FetchReach'"),
                                       (["causal.phi_sim=1.5"], "causal.phi_sim=1.5")])
def test_a_refused_run_prints_one_line_and_leaves_no_run_dir(tmp_path, args, name):
    out = tmp_path / "run"
    r = _train([*args, f"hydra.run.dir={out}"], cwd=tmp_path, env={k: v for k, v in ENV.items() if k != "HYDRA_FULL_ERROR"})
    text = r.stdout + r.stderr
    assert r.returncode == 1 and "Traceback" not in text, text[-3000:]
    assert len([line for line in text.splitlines() if name in line]) == 1, text[-3000:]
    assert not out.exists()


def test_resuming_a_finished_run_through_the_cli_touches_no_file(tmp_path):
    out = tmp_path / "run"
    r = _train(["exploration=none", "algo.n_steps=128", "frames=256", "eval.episodes=1", "logger.progress=false",
                f"hydra.run.dir={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    before = {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*")}
    r = _train([f"resume={out}"], cwd=tmp_path)
    assert r.returncode == 0 and "this run finished at 256 frames" in r.stderr
    assert {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*")} == before  # train.log included


def test_cli_negative_budget_fails_with_the_key(tmp_path):
    r = _train(["frames=-5", f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, timeout=120)
    assert r.returncode != 0 and "frames=-5 is out of range" in r.stderr


def test_cli_multirun_joblib(tmp_path):
    r = _train(["-m", "seed=0,1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "frames=256",
                "algo.n_steps=128", "eval.episodes=2", "logger.progress=false",
                f"hydra.sweep.dir={tmp_path / 'mr'}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    summaries = sorted(Path(tmp_path / "mr").glob("*/summary.json"))
    assert len(summaries) == 2
    assert {json.loads(p.read_text())["seed"] for p in summaries} == {0, 1}
    # the sweep ends in the aggregation
    r = subprocess.run([sys.executable, "-m", "vacerl_rl.aggregate", str(tmp_path / "mr"), "--out",
                        str(tmp_path / "table"), "--expected-seeds", "0", "1"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    md = (tmp_path / "table.md").read_text()
    assert "| FL-4x4, n_steps 128 | **" in md and "(2)" in md and "missing" not in md  # both seeds, in bold


def test_cli_unknown_key_names_it(tmp_path):
    r = _train(["frame=10"], cwd=tmp_path)
    assert r.returncode != 0
    assert "Could not override 'frame'" in r.stderr


def test_cli_unknown_task_lists_options(tmp_path):
    r = _train(["task=MG-9"], cwd=tmp_path)
    assert r.returncode != 0
    assert "MG-9" in r.stderr and "FL-4x4" in r.stderr


def _compose(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def test_wrong_type_fails_at_start():
    with pytest.raises((ConfigCompositionException, ValidationError)) as e:
        _compose(["frames=many"])
    assert "frames" in str(e.value) or "many" in str(e.value.__cause__)


def test_unknown_nested_key():
    with pytest.raises((ConfigCompositionException, ConfigKeyError)) as e:
        _compose(["causal.MM=3"])
    assert "MM" in str(e.value) or "MM" in str(e.value.__cause__)


def test_defaults_follow_the_paper():
    cfg = _compose([])
    # the main job: short PPO rollouts, 10k frames, a round every 4k frames (docs/design.md, "The main job")
    assert cfg.algo.n_steps == 256 and cfg.frames == 10000 and cfg.schedule.rebuild_every == 4000
    assert cfg.algo.ent_coef == 0.001 and cfg.algo.batch_size == 64
    assert cfg.eval.episodes == 50
    assert (cfg.causal.T, cfg.causal.F_s, cfg.causal.Q_s, cfg.causal.phi_causal) == (10, 600, 600, 0.7)
    paper = _compose(["experiment=table1/fl4x4"])  # the paper's setting: SB3's PPO, 5k frames
    assert paper.algo.n_steps == 2048 and paper.frames == 5000 and paper.schedule.rebuild_every == 2000
    assert _compose(["experiment=table1/fl4x4", "algo=ppo_small"]).algo.n_steps == 256
    stage = _compose(["causal=paper"]).causal
    assert stage.score == "attention" and stage.attention_order and not stage.reduce_shortcuts
    assert stage.min_precedence is None and stage.support_order_tol is None and stage.min_contrast is None
    assert stage.explain_away is None
    delta = _compose(["task=MG-2", "causal=delta"]).causal  # steps as what the action changed
    assert delta.step_input == "delta" and delta.mode == "exact" and delta.score == "support_contrast"


@pytest.mark.parametrize("overrides, steps", [
    (["task=MG-2"], ("delta", "exact")),  # MiniGrid: what the action changed, matched exactly
    (["task=MG-2", "causal.step_input=observation"], ("observation", "obs_cos")),
    (["task=MG-2", "causal=paper"], ("observation", "obs_cos")),  # the paper's (o, a)
    (["task=MG-2", "causal.mode=obs_cos"], ("delta", "obs_cos")),
    (["task=MH-1"], ("observation", "obs_cos")),
    (["task=FL-4x4"], ("observation", "exact")),
    (["task=FetchReach"], ("observation", "step_cos")),
])
def test_the_stage_takes_the_tasks_steps_where_the_config_leaves_them_unset(overrides, steps):
    from vacerl_rl.envs import TASKS
    cfg = _compose(overrides)
    resolved = TASKS[cfg.task.id].steps_config(OmegaConf.to_object(cfg.causal))
    assert (resolved.step_input, resolved.mode) == steps


def test_every_config_file_ships_in_the_wheel():
    """``vacerl-train`` reads ``vacerl_rl/conf`` (a link to ``conf/``); the wheel carries only the
    files the package-data globs in pyproject.toml match, so a config nested deeper than they reach
    would be missing from a non-editable install."""
    import fnmatch

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+

    root = Path(__file__).resolve().parent.parent
    assert Path(CONF_DIR).resolve() == (root / "conf").resolve()
    globs = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][
        "vacerl_rl.conf"]
    files = [p.relative_to(CONF_DIR).as_posix() for p in Path(CONF_DIR).rglob("*") if p.is_file()
             and "__pycache__" not in p.parts]
    assert "config.yaml" in files and len(files) > 20
    missed = [f for f in files if not any(fnmatch.fnmatch(f, g) and f.count("/") == g.count("/")
                                          for g in globs)]
    assert not missed, f"not matched by pyproject package-data {globs}: {missed}"
