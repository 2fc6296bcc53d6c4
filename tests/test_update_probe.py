"""experiments/update_probe.py: a checkpoint's next PPO update measured, the run untouched."""

import sys
from pathlib import Path

import pytest
from test_outer_loop import _base, _cfg
from test_round_from_checkpoint import _digest

from vacerl_rl.train import run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import update_probe  # noqa: E402


def test_the_next_update_is_measured_per_variant_and_the_run_stays_as_it_was(tmp_path):
    part = run(_cfg(_base("vacerl") + ["stop_after_frames=1024"]), tmp_path / "run")
    assert part["interrupted"]
    ckpt = tmp_path / "run" / "checkpoint.pt"
    before = _digest(tmp_path / "run")
    (as_run,), names = update_probe.probe(ckpt, 1)
    assert names == ["left", "down", "right", "up"] and as_run.frames == 1024 + 256
    assert as_run.kl_mean > 0 and as_run.kl_max >= as_run.kl_mean and as_run.minibatches is None
    assert sum(as_run.before) == pytest.approx(1.0) and sum(as_run.after) == pytest.approx(1.0)
    (again,), _ = update_probe.probe(ckpt, 1)
    assert again == as_run  # the same batch and update from the same checkpoint
    (bounded,), _ = update_probe.probe(ckpt, 1, algo={"target_kl": 1e-6})
    assert bounded.before == as_run.before and bounded.minibatches < 2 * 4  # stopped before its 2 epochs of 4
    assert bounded.kl_mean < as_run.kl_mean
    (slow,), _ = update_probe.probe(ckpt, 1, algo={"lr": 1e-6, "normalize_advantage": False})
    assert slow.kl_mean < as_run.kl_mean / 10  # settings the updater reads when it is built take effect too
    kls = update_probe.shuffles(ckpt, 2, [1.0, 0.0])
    assert sorted(kls) == [0.0, 1.0] and all(len(v) == 2 and min(v) > 0 for v in kls.values())
    assert kls[1.0][0] != kls[1.0][1]  # another minibatch order, another update
    assert update_probe.shuffles(ckpt, 2, [1.0, 0.0]) == kls  # each order from the checkpoint's state again
    assert _digest(tmp_path / "run") == before  # no file of the run changed, none was added
    with pytest.raises(SystemExit, match="no such checkpoint file"):
        update_probe.probe(tmp_path / "nowhere.pt")
    with pytest.raises(SystemExit, match="expected FIELD=VALUE with FIELD a PPO setting of the update"):
        update_probe.main([str(ckpt), "--set", "frames=3"])
