"""The late-observation condition (PolicyConfig.obs_delay): training windows and rollouts."""
import numpy as np
import pytest
import torch

import policy.evaluate as ev
from policy import data
from policy.model import PolicyConfig, TrajectoryPolicy, load_checkpoint, save_checkpoint
from policy.train import WindowSampler

SEED = 13
SMALL = dict(token_dim=16, hidden=32, layers=1, head_hidden=32)


@pytest.fixture(scope="module")
def sets():
    print(f"data seed {SEED}")
    return data.generate(SEED, {"train": 2, "test": 1})


def test_training_windows_see_the_observation_of_delay_frames_earlier(sets):
    now = WindowSampler(sets["train"], PolicyConfig(variant="baseline", take=1, **SMALL),
                        np.random.default_rng(SEED))
    late = WindowSampler(sets["train"], PolicyConfig(variant="baseline", take=1, obs_delay=3,
                                                     **SMALL), np.random.default_rng(SEED))
    o_now, *_, p_now, g_now = now.batch(16)
    o_late, *_, p_late, g_late = late.batch(16)
    # tool position and rotation carry no perception noise: frame j of a late window is frame
    # j - 3 of the same window on time; the targets stay those of frame j
    assert torch.equal(o_late[:, 3:, :9], o_now[:, :-3, :9])
    assert not torch.equal(o_late[:, :, :9], o_now[:, :, :9])
    assert torch.equal(p_late, p_now) and torch.equal(g_late, g_now)


def constant_mover(delay):
    """A baseline whose action is a constant small move, whatever it observes."""
    torch.manual_seed(SEED)
    model = TrajectoryPolicy(PolicyConfig(variant="baseline", take=1, obs_delay=delay, **SMALL))
    with torch.no_grad():
        model.pose_heads.weights[-1].zero_()
        model.pose_heads.biases[-1].copy_(torch.tensor([[0.2], [-0.1], [0.0], [0], [0], [0]]))
        model.gripper_head[-1].weight.zero_()
        model.gripper_head[-1].bias.fill_(5.0)
    return model.eval()


def test_a_rollout_hands_the_policy_the_observation_taken_delay_steps_earlier(sets, monkeypatch):
    ds = sets["test"]
    pushed = {}
    original = ev.Planner.push

    def push(self, which, obs, real):
        pushed.setdefault(self.model.cfg.obs_delay, []).append(obs[:, :3].copy())
        return original(self, which, obs, real)
    monkeypatch.setattr(ev.Planner, "push", push)
    for d in (0, 4):
        ev.rollout(constant_mover(d), [ds.tasks()], ds.init_p, ds.init_R, seed=SEED, max_steps=30)
    now, late = np.array(pushed[0]), np.array(pushed[4])
    assert np.array_equal(late[4:], now[:-4])           # the same world, seen 4 steps late
    assert np.array_equal(late[:4], np.repeat(now[:1], 4, axis=0))   # the first one until then


def test_late_checkpoints_round_trip_and_older_ones_load_as_on_time(tmp_path):
    model = constant_mover(5)
    save_checkpoint(tmp_path / "late.pt", model)
    back, _ = load_checkpoint(tmp_path / "late.pt")
    assert back.cfg.obs_delay == 5 and back.cfg.name == "baseline late5"
    ckpt = torch.load(tmp_path / "late.pt", weights_only=False)
    del ckpt["config"]["obs_delay"]                     # written before the key existed
    torch.save(ckpt, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt")[0].cfg.obs_delay == 0
    with pytest.raises(ValueError, match="obs_delay"):
        PolicyConfig(obs_delay=12)
