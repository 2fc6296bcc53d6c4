import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv

from vacerl_rl.data import SuccessBuffer
from vacerl_rl.envs import make_env


def _collect(buf, env, fpb, total):
    torch.manual_seed(0)  # the random policy draws from torch's global generator
    col = Collector(env, None, frames_per_batch=fpb, total_frames=total)
    col.set_seed(0)
    successes = 0
    for batch in col:
        successes += int(batch["next", "success"].sum())
        buf.extend_from_batch(batch)
    col.shutdown()
    return successes


@pytest.mark.parametrize("serial", [False, True])
def test_keeps_exactly_the_successful_episodes_across_batches(serial):
    env = make_env("FL-4x4", seed=0) if not serial else SerialEnv(2, lambda: make_env("FL-4x4", seed=None))
    if serial:
        env.set_seed(0)
    buf = SuccessBuffer(capacity=1000, max_len=100)
    successes = _collect(buf, env, 64, 6000)  # 64-frame batches: many episodes span two batches
    assert successes > 0 and len(buf) == successes
    eps = buf.episodes()
    for k in range(min(len(buf), 10)):  # replaying a stored episode reaches the goal on its last step
        n = int(eps["length"][k, 0])
        replay = make_env("FL-4x4", seed=0)
        td = replay.reset()
        assert torch.equal(td["observation"], eps["observation"][k, 0])
        for t in range(n):
            td["action"] = eps["action"][k, t]
            td = replay.step(td)
            assert bool(td["next", "success"]) == (t == n - 1)
            td = td["next"]


def test_evicts_oldest_past_capacity():
    buf = SuccessBuffer(capacity=3, max_len=100)
    successes = _collect(buf, make_env("FL-4x4", seed=0), 200, 4000)
    assert successes > 3 and len(buf) == 3


def test_on_disk_storage(tmp_path):
    buf = SuccessBuffer(capacity=50, max_len=100, scratch_dir=str(tmp_path / "buf"))
    _collect(buf, make_env("FL-4x4", seed=0), 200, 3000)
    assert len(buf) > 0 and any((tmp_path / "buf").iterdir())


def test_empty_buffer_error():
    with pytest.raises(ValueError, match="no successful episode"):
        SuccessBuffer(capacity=3, max_len=10).episodes()


def test_failure_store_keeps_the_other_episodes_bounded():
    buf = SuccessBuffer(capacity=1000, max_len=100, failure_capacity=7)
    successes = _collect(buf, make_env("FL-4x4", seed=0), 64, 3000)
    assert successes == len(buf) > 0
    assert len(buf.failures) == 7 and buf.episodes_seen > successes + 7  # the ring kept the 7 latest
    both = buf.episodes(with_failures=True)
    assert both.shape[0] == len(buf) + 7
    assert both["success"][:, 0].tolist() == [True] * len(buf) + [False] * 7
    assert "success" not in buf.episodes().keys()
    again = SuccessBuffer(capacity=1000, max_len=100, failure_capacity=7)
    again.load_checkpoint_state(buf.checkpoint_state())
    assert torch.equal(again.episodes(with_failures=True)["observation"], both["observation"])


def test_a_restored_failure_ring_goes_on_overwriting_the_oldest():
    """The failure ring's cursor travels with the checkpoint: after a restore, new failures replace
    the same slots as in the buffer that never stopped."""
    buf = SuccessBuffer(capacity=1000, max_len=100, failure_capacity=7)
    _collect(buf, make_env("FL-4x4", seed=0), 64, 1500)
    again = SuccessBuffer(capacity=1000, max_len=100, failure_capacity=7)
    again.load_checkpoint_state(buf.checkpoint_state())
    for b in (buf, again):  # the same further batches into both
        _collect(b, make_env("FL-4x4", seed=1), 64, 640)
    assert buf.episodes_seen == again.episodes_seen
    torch.testing.assert_close(again.episodes(with_failures=True), buf.episodes(with_failures=True))


def _episodes_batch(outcomes: list[str]) -> TensorDict:
    """A flat collector-like batch of two-step episodes, one per letter: ``s`` success, ``f``
    failure, ``p`` (last only) still running; each step's observation is its episode's index."""
    rows = []
    for i, o in enumerate(outcomes):
        for t in range(2):
            end = t == 1 and o != "p"
            rows.append(TensorDict({"observation": torch.full((3,), float(i)), "action": torch.tensor(0),
                                    ("collector", "traj_ids"): torch.tensor(i),
                                    ("next", "done"): torch.tensor([end]),
                                    ("next", "success"): torch.tensor([end and o == "s"])}, []))
    return torch.stack(rows)


def test_failures_per_success_keeps_only_the_failures_just_before_each_success():
    buf = SuccessBuffer(capacity=10, max_len=4, failure_capacity=10, failures_per_success=2)
    # episodes 0-8: f f f s f s f f (running); then the running one succeeds in the next batch
    assert buf.extend_from_batch(_episodes_batch(list("fffsfsffp"))) == 2
    held = sorted(int(x) for x in buf.failures[:]["observation"][:, 0, 0])
    assert held == [1, 2, 4]  # the two failures before success 3, the one before success 5
    rest = _episodes_batch(list("fffsfsffp"))[-2:]  # the running episode 8, now ending in success
    rest["next", "done"][-1] = True
    rest["next", "success"][-1] = True
    again = SuccessBuffer(capacity=10, max_len=4, failure_capacity=10, failures_per_success=2)
    again.load_checkpoint_state(buf.checkpoint_state())  # the waiting failures 6 and 7 go with it
    for b in (buf, again):
        assert b.extend_from_batch(rest[-1:]) == 1
        assert sorted(int(x) for x in b.failures[:]["observation"][:, 0, 0]) == [1, 2, 4, 6, 7]
    recent = SuccessBuffer(capacity=10, max_len=4, failure_capacity=10)
    recent.extend_from_batch(_episodes_batch(list("fffsfsffp")))
    assert sorted(int(x) for x in recent.failures[:]["observation"][:, 0, 0]) == [0, 1, 2, 4, 6, 7]
