"""Closed-loop metrics and the teacher-forced error (policy/evaluate.py)."""
import dataclasses

import numpy as np
import pytest
import torch

from policy import data
from policy.actions import POS_SCALE, ROT_SCALE
from policy.evaluate import (CHANNELS, MAX_STEPS, expert_replay, open_loop_step_error,
                             path_distance, rollout, trajectory_errors)
from policy.model import PolicyConfig, TrajectoryPolicy
from policy.sim import REACH

SEED = 5
SMALL = dict(token_dim=16, hidden=32, layers=1, head_hidden=32)


@pytest.fixture(scope="module")
def test_set():
    print(f"data seed {SEED}")
    return data.generate(SEED, {"test": 3})["test"]


def still_baseline():
    """A baseline whose every action is zero motion with the gripper open."""
    torch.manual_seed(SEED)
    model = TrajectoryPolicy(PolicyConfig(variant="baseline", take=1, **SMALL)).eval()
    with torch.no_grad():
        model.pose_heads.weights[-1].zero_()
        model.pose_heads.biases[-1].zero_()
        model.gripper_head[-1].weight.zero_()
        model.gripper_head[-1].bias.fill_(5.0)
    return model


def test_a_perfect_expert_replay_scores_zero_on_the_floor_free_metrics_only(test_set):
    pos, success, end = expert_replay(test_set)
    assert np.all(success <= test_set.length)          # every demonstration succeeds ...
    assert np.any(success < test_set.length)           # ... and most go on afterwards
    err = trajectory_errors(pos, test_set, success, end)
    print({k: float(np.mean(v)) for k, v in err.items()})
    assert np.max(err["rmse_full"]) < 1e-9 and np.max(err["path"]) < 1e-9
    assert np.mean(err["rmse"]) > 5.0                  # the frozen metric's floor (mm)


def test_path_distance_ignores_timing_but_not_the_path():
    s = np.linspace(0, 1, 200)[:, None]
    demo = np.concatenate([s * 0.2, np.sin(3 * s) * 0.05, 0 * s], axis=1)
    u = np.linspace(0, 1, 70)[:, None] ** 2                     # other speed and sampling
    fast = np.concatenate([u * 0.2, np.sin(3 * u) * 0.05, 0 * u], axis=1)
    assert path_distance(fast, demo) < 1e-4                     # < 0.1 mm
    shifted = demo + np.array([0.0, 0.0, 0.01])
    assert path_distance(shifted, demo) == pytest.approx(0.01, rel=1e-6)
    half = demo[:100]                                           # stopped half way
    assert path_distance(half, demo) > 0.01


def test_running_on_after_success_changes_neither_success_nor_inferences(test_set):
    idx = np.flatnonzero(test_set.ep_family == REACH)[:2]
    tasks = test_set.tasks(idx)
    tasks = dataclasses.replace(tasks, goal_p=test_set.init_p[idx].copy())   # done at step 1
    model = still_baseline()
    args = ([tasks], test_set.init_p[idx], test_set.init_R[idx])
    short = rollout(model, *args, seed=SEED)
    long = rollout(model, *args, seed=SEED, run_to=np.array([20, 30]))
    assert np.all(short.success) and np.all(long.success)
    assert np.all(short.steps == 1) and np.all(long.steps == 1)
    assert np.all(short.inferences == 1) and np.all(long.inferences == 1)
    assert list(short.end_steps) == [1, 1] and list(long.end_steps) == [20, 30]
    with pytest.raises(ValueError, match="single tasks"):
        rollout(model, [tasks, tasks], *args[1:], run_to=np.array([5, 5]))


def test_teacher_forced_error_covers_every_channel_gripper_included(test_set):
    e = open_loop_step_error(still_baseline(), test_set)
    assert tuple(e["channels"]) == CHANNELS
    # a model that never moves and never closes: the error is the expert's own action RMS,
    # and the gripper is wrong exactly where the expert's gripper is closed (frames t >= 11)
    frames = np.concatenate([np.arange(s + 11, s + L) for s, L in zip(test_set.start,
                                                                      test_set.length)])
    a = test_set.actions[frames]
    scale = np.array([POS_SCALE] * 3 + [ROT_SCALE] * 3)
    want = np.sqrt(np.mean((a[:, :6] / scale) ** 2, axis=0)) * 1e3
    got = np.array([e["channels"][c] for c in CHANNELS[:6]])
    assert np.allclose(got, want, rtol=1e-4, atol=1e-4)
    assert e["channels"]["gripper"] == pytest.approx(100 * np.mean(a[:, 6] < 0), abs=1e-6)
    assert e["channels"]["gripper"] > 0


def test_the_seed_table_lists_every_seed_and_their_mean(tmp_path):
    import json
    from policy.report import seed_table
    m = {"success": 0.5, "rmse_mm": 40.0, "path_mm": 8.0, "inferences": 100.0}
    for seed, succ in ((0, 0.5), (1, 0.8)):
        (tmp_path / str(seed)).mkdir()
        res = {"name": "baseline", "seen": {**m, "success": succ}, "unseen": m}
        (tmp_path / str(seed) / "results.json").write_text(json.dumps(
            {"config": {"seed": seed}, "results": [res]}))
    rows = seed_table([tmp_path / "0", tmp_path / "1"]).splitlines()
    assert "seeds 0, 1" in rows[0]
    assert rows[2].startswith("| baseline | seen | 0.50 / 0.80 | 0.65 |")
