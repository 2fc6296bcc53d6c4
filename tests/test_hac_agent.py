"""HAC's transitions on a scripted 2-level episode in a 1-D goal env: hindsight actions, hindsight
goals and the subgoal-testing penalty, value for value."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from vacerl_rl.algos.hac_agent import HACAgent, HACConfig
from vacerl_rl.envs.goal_space import GoalSpace

GOAL = 3.0


class LineGoalEnv(EnvBase):
    """x in R, action in [-1, 1] moves it; the achieved goal is x, the desired goal 3."""

    def __init__(self):
        super().__init__(batch_size=[])
        self.observation_spec = Composite(observation=Unbounded(1), achieved_goal=Unbounded(1),
                                          desired_goal=Unbounded(1), success=Categorical(2, shape=(), dtype=torch.bool))
        self.action_spec = Bounded(-1.0, 1.0, shape=(1,))
        self.reward_spec = Unbounded(1)
        self.x = torch.zeros(1)

    def _obs(self):
        return {"observation": self.x.clone(), "achieved_goal": self.x.clone(), "desired_goal": torch.tensor([GOAL])}

    def _reset(self, td):
        self.x = torch.zeros(1)
        return TensorDict({**self._obs(), "success": torch.tensor(False), "done": torch.tensor([False]),
                           "terminated": torch.tensor([False])}, [])

    def _step(self, td):
        self.x = self.x + td["action"]
        reached = bool((self.x - GOAL).abs() <= 0.1)
        return TensorDict({**self._obs(), "reward": torch.tensor([0.0 if reached else -1.0]),
                           "success": torch.tensor(reached), "done": torch.tensor([False]),
                           "terminated": torch.tensor([False])}, [])

    def _set_seed(self, seed):
        return seed


def _scripted_agent(test_rate: float) -> HACAgent:
    """Level 1 proposes 1.0, then 5.0; level 0 always moves +0.5 (H = 2)."""
    cfg = HACConfig(levels=2, horizon=2, her_goals=1, test_rate=test_rate, random_prob=0.0, updates=0)
    gs = GoalSpace([0], torch.tensor([-10.0]), torch.tensor([10.0]), threshold=0.1)
    agent = HACAgent(LineGoalEnv(), cfg, gs)
    subgoals = iter([torch.tensor([1.0]), torch.tensor([5.0])])
    agent._draw = lambda i, obs, goal, deterministic: next(subgoals) if i == 1 else torch.tensor([0.5])
    return agent


def _rows(level) -> list[tuple]:
    td = level.buffer.storage.get(torch.arange(len(level.buffer)))
    return [(float(t["observation"]), float(t["action"]), float(t["desired_goal"]), float(t["next", "reward"]),
             bool(t["next", "terminated"]), float(t["next", "observation"])) for t in td]


def test_hindsight_action_and_goal_transitions():
    agent = _scripted_agent(test_rate=0.0)
    episode = agent.run_episode(train=True)
    assert episode["observation"].squeeze(-1).tolist() == [0.0, 0.5, 1.0, 1.5]
    assert bool(episode["next", "done"][-1]) and not bool(episode["next", "success"][-1])
    assert [float(g) for g in agent.top_subgoals] == [1.0, 5.0]  # what the top level proposed, as logged
    # (state, action, goal, reward, terminated, next state)
    assert _rows(agent.levels[1]) == [
        (0.0, 1.0, 3.0, -1.0, False, 1.0),  # subgoal 1.0 reached: the action stays
        (1.0, 2.0, 3.0, -1.0, False, 2.0),  # subgoal 5.0 missed: replaced by the reached 2.0
        (0.0, 1.0, 2.0, -1.0, False, 1.0),  # hindsight goal: the sequence's last achieved goal, 2.0
        (1.0, 2.0, 2.0, 0.0, True, 2.0),
    ]
    assert _rows(agent.levels[0]) == [
        (0.0, 0.5, 1.0, -1.0, False, 0.5),  # first subgoal 1.0: reached on the second attempt
        (0.5, 0.5, 1.0, 0.0, True, 1.0),
        (0.0, 0.5, 1.0, -1.0, False, 0.5),  # its hindsight goal is the same 1.0
        (0.5, 0.5, 1.0, 0.0, True, 1.0),
        (1.0, 0.5, 5.0, -1.0, False, 1.5),  # second subgoal 5.0: both attempts miss
        (1.5, 0.5, 5.0, -1.0, False, 2.0),
        (1.0, 0.5, 2.0, -1.0, False, 1.5),  # hindsight goal 2.0, reached at the last step
        (1.5, 0.5, 2.0, 0.0, True, 2.0),
    ]


def test_missed_tested_subgoal_is_penalised_with_minus_h():
    agent = _scripted_agent(test_rate=1.0)
    agent.run_episode(train=True)
    rows = _rows(agent.levels[1])
    penalties = [r for r in rows if r[3] == -2.0]
    assert penalties == [(1.0, 5.0, 3.0, -2.0, True, 2.0)]  # the proposed (missed) subgoal, discount 0
    assert len(rows) == 5  # two hindsight actions, the penalty, two hindsight goals


def test_evaluation_stores_nothing():
    agent = _scripted_agent(test_rate=0.0)
    agent.run_episode(train=False)
    assert [len(level.buffer) for level in agent.levels] == [0, 0]


@pytest.mark.parametrize("bad", [{"horizon": 0}, {"test_rate": 1.5}, {"levels": 0}])
def test_config_ranges(bad):
    with pytest.raises(ValueError, match=f"algo.{next(iter(bad))}="):
        HACConfig(**bad)
