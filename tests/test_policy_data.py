"""Synthetic demonstrations (policy/data.py) and the kinematic world (policy/sim.py)."""
from dataclasses import fields

import numpy as np
import pytest

from golden.robot import load_robot
from policy import data
from policy.actions import apply, yaw_down
from policy.sim import FAMILIES, OBS_DIM, World, add_perception_noise

COUNTS = {"train": 2, "val": 1, "test": 1, "unseen": 1}
SEED = 20261213


@pytest.fixture(scope="module")
def sets():
    print(f"data seed {SEED}")
    return data.generate(SEED, COUNTS)


def test_generator_is_deterministic(sets):
    again = data.generate(SEED, COUNTS)
    for split in sets:
        for f in fields(data.DemoSet):
            assert np.array_equal(getattr(sets[split], f.name), getattr(again[split], f.name)), \
                (split, f.name)
    other = data.generate(SEED + 1, {"train": 2})
    assert not np.array_equal(other["train"].actions[:50], sets["train"].actions[:50])


def test_every_family_in_every_split(sets):
    for split, d in sets.items():
        assert sorted(np.unique(d.ep_family)) == list(range(len(FAMILIES)))
        assert d.n_episodes == COUNTS[split] * len(FAMILIES)


def test_actions_follow_calvin_conventions(sets):
    for d in sets.values():
        assert np.all(np.abs(d.actions[:, :6]) <= 1.0)
        assert set(np.unique(d.actions[:, 6])) <= {-1.0, 1.0}
        assert d.observations().shape == (len(d.episode), OBS_DIM)


def test_undisturbed_states_are_the_integrated_actions(sets):
    d = sets["test"]
    for e in range(d.n_episodes):
        s, n = d.start[e], d.length[e]
        p, R = d.init_p[e], d.init_R[e]
        for t in range(n):
            assert np.allclose(d.ee_p[s + t], p, atol=1e-12)
            p, R = apply(p, R, d.actions[s + t, :6])
            p[2] = max(p[2], 0.005)
        assert np.allclose(d.final_p[e], p, atol=1e-12)


def test_targets_are_cumulated_future_actions(sets):
    d = sets["train"]
    s, n = d.start[0], d.length[0]
    t = 5
    want = np.cumsum(d.actions[s + t:s + t + 9, :6], axis=0)
    assert np.allclose(d.points[s + t], want)
    assert np.array_equal(d.grip[s + t], (d.actions[s + t:s + t + 9, 6] > 0).astype(float))
    last = s + n - 1                      # past the end: no motion, gripper held
    assert np.allclose(d.points[last, 1:], d.points[last, :1])


def test_demos_succeed_and_doing_nothing_does_not(sets):
    d = sets["test"]
    world = World(d.tasks(), d.init_p, d.init_R)
    assert not np.any(world.success())
    for _ in range(5):
        world.step(np.concatenate([np.zeros((d.n_episodes, 6)), np.ones((d.n_episodes, 1))], 1))
    assert not np.any(world.success())
    world = World(d.tasks(), d.init_p, d.init_R)
    for t in range(int(d.length.max())):
        a = np.array([d.actions[d.start[e] + min(t, d.length[e] - 1)] for e in range(d.n_episodes)])
        world.step(a, active=t < d.length)
    assert np.all(world.success())


def test_unseen_split_holds_out_parameter_combinations():
    rng = np.random.default_rng(SEED)
    for fam in range(len(FAMILIES)):
        seen = data.sample_tasks(rng, fam, 200, unseen=False)
        unseen = data.sample_tasks(rng, fam, 50, unseen=True)
        assert len(seen) == 200 and len(unseen) == 50
        # the held-out combinations use the object's y bin (every family but reach)
        if fam != 0:
            by = np.minimum(((unseen.obj_p[:, 1] + 0.2) / 0.4 * 3).astype(int), 2) if fam != 2 \
                else np.minimum(((unseen.obj_p[:, 1] + 0.15) / 0.3 * 3).astype(int), 2)
            assert set(np.unique(by)) <= {0, 2}


def test_ik_rejects_unreachable_and_accepts_reachable():
    robot = load_robot("panda")
    pos = np.array([[[0.5, 0.0, 0.2]], [[1.4, 0.0, 0.3]]])
    rot = np.broadcast_to(yaw_down(np.zeros(1)), (2, 1, 3, 3))
    ok = data.ik_reachable(robot, pos, rot, np.ones((2, 1), bool))
    assert ok.tolist() == [True, False]


def test_perception_noise_is_consistent(sets):
    rng = np.random.default_rng(SEED)
    d = sets["test"]
    obs = d.observations()[:3]
    noisy = add_perception_noise(obs, rng, 0.01)
    n_obj, n_goal = noisy[:, 10:13] - obs[:, 10:13], noisy[:, 15:18] - obs[:, 15:18]
    assert np.allclose(noisy[:, 20:23] - obs[:, 20:23], 5 * n_obj)
    assert np.allclose(noisy[:, 23:26] - obs[:, 23:26], 5 * (n_goal - n_obj))
    assert np.array_equal(noisy[:, :10], obs[:, :10])


def test_world_refuses_bad_actions(sets):
    d = sets["test"]
    world = World(d.tasks(), d.init_p, d.init_R)
    with pytest.raises(ValueError, match="actions"):
        world.step(np.full((d.n_episodes, 7), np.nan))
    with pytest.raises(ValueError, match="actions"):
        world.step(np.zeros((d.n_episodes, 6)))
