"""Seeded synthetic Panda demonstrations (synthetic tasks, not CALVIN).

`generate(seed, counts)` returns {split: DemoSet} for the splits train / val / test (seen task
parameters) and unseen (held-out task-parameter combinations). Every demonstration is:

1. task parameters sampled inside the Panda's workspace (policy/sim.py families), plus a random
   start pose of the tool (pointing down, random yaw, gripper open);
2. a scripted expert plan: minimum-jerk moves (straight or curved through a Bezier control point)
   between key poses, gripper closes / opens with short holds, speeds drawn per demo below the
   CALVIN limits (2 cm and 0.05 rad per step);
3. executed at 30 Hz in the kinematic world, actions computed by tracking the plan from the
   world's current pose; in train / val demos the executed actions carry a small random
   disturbance (DART-style, per-demo std up to DISTURBANCE scaled units = 4 mm / 0.01 rad per
   step) while the recorded actions are the expert's corrections, so policies learn to recover;
   test and unseen demos are undisturbed (their states are exactly the integrated actions and
   serve as ground truth);
4. kept only if the task succeeds in the world and the tool path is reachable: damped-least-
   squares IK on golden.robot's Panda (golden.tsctc kinematics), tracked along the path every
   IK_STRIDE frames, must reach every sample within 1 mm / 0.01 rad inside the joint limits.

Splits: each family has two task parameters (a, b) (e.g. pick_place: block y, goal y), each cut in
three bins; the combinations (0, 2) and (2, 0) are held out of train / val / test and form the
unseen split (the paper's seen vs unseen).

Per frame t of an episode of length L the set stores the world state before action t, the action
(CALVIN rel_actions, policy/actions.py) and, precomputed, Corki's targets: points[t, k] =
sum of actions t .. t+k (k = 0..8, pose channels, zero past the episode end) and grip[t, k] =
gripper open (1) / closed (0) after step t+k (held past the end).
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, fields

import numpy as np

from golden.robot import load_robot
from golden.tsctc import end_effector, jacobian, link_pass, orientation_error
from policy.actions import CLOSED, OPEN, encode, wrap, yaw_down
from policy.sim import (FAMILIES, OBJ_HEIGHT, PICK_PLACE, PUSH, PUSH_RADIUS, REACH, ROTATE, SLIDE,
                        Tasks, World, observation, rail_dir)

N_POINTS = 9
IK_STRIDE = 6
IK_POS_TOL = 1e-3
IK_ROT_TOL = 1e-2
HELD_OUT = ((0, 2), (2, 0))
SPLITS = ("train", "val", "test", "unseen")
DEFAULT_COUNTS = {"train": 200, "val": 20, "test": 40, "unseen": 40}   # per family
DISTURBANCE = 0.2          # max per-demo std of the injected disturbance, scaled units (train/val)
ROT_AXES_NOISE = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 1.0])   # the tool stays pointing down


@dataclass
class DemoSet:
    """Frames of many episodes, concatenated. Per frame (F, ...); per episode (E, ...)."""
    ee_p: np.ndarray
    ee_R: np.ndarray
    gripper: np.ndarray
    obj_p: np.ndarray
    obj_yaw: np.ndarray
    goal_p: np.ndarray
    goal_yaw: np.ndarray
    family: np.ndarray
    actions: np.ndarray     # (F, 7)
    points: np.ndarray      # (F, 9, 6)
    grip: np.ndarray        # (F, 9) 1 open, 0 closed
    episode: np.ndarray     # (F,) episode index
    start: np.ndarray       # (E,) first frame of each episode
    length: np.ndarray      # (E,)
    ep_family: np.ndarray   # (E,)
    init_p: np.ndarray      # (E, 3) tool start position
    init_R: np.ndarray      # (E, 3, 3)
    final_p: np.ndarray     # (E, 3) tool position after the last action
    task_obj_p: np.ndarray  # (E, 3) task parameters (see policy.sim.Tasks)
    task_obj_yaw: np.ndarray
    task_goal_p: np.ndarray
    task_goal_yaw: np.ndarray
    task_rail_s: np.ndarray
    task_rail_len: np.ndarray

    def tasks(self, idx=None) -> Tasks:
        idx = np.arange(len(self.start)) if idx is None else np.asarray(idx)
        return Tasks(family=self.ep_family[idx], obj_p=self.task_obj_p[idx],
                     obj_yaw=self.task_obj_yaw[idx], goal_p=self.task_goal_p[idx],
                     goal_yaw=self.task_goal_yaw[idx], rail_s=self.task_rail_s[idx],
                     rail_len=self.task_rail_len[idx])

    def observations(self):
        """(F, OBS_DIM) noise-free observation vectors (policy.sim.observation)."""
        return observation(self.ee_p, self.ee_R, self.gripper, self.obj_p, self.obj_yaw,
                           self.goal_p, self.goal_yaw, self.family)

    def trajectory(self, e):
        """Tool positions (length + 1, 3) of episode e: the states then the final position."""
        s, n = self.start[e], self.length[e]
        return np.concatenate([self.ee_p[s:s + n], self.final_p[e][None]])

    @property
    def n_episodes(self):
        return len(self.start)


# ---------------------------------------------------------------- task parameter sampling

def _uniform(rng, lo, hi, n):
    return rng.uniform(lo, hi, n)


def _bins(a, b):
    return np.minimum((a * 3).astype(int), 2), np.minimum((b * 3).astype(int), 2)


def sample_tasks(rng, family: int, count: int, unseen: bool) -> Tasks:
    """`count` task parameters of `family` from the seen or the held-out (unseen) combinations."""
    out, have = [], 0
    while have < count:
        n = 4 * (count - have) + 16
        a, b = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        x_obj = _uniform(rng, 0.42, 0.62, n)
        obj = np.stack([x_obj, -0.2 + 0.4 * a, np.full(n, OBJ_HEIGHT)], 1)
        obj_yaw = _uniform(rng, -0.7, 0.7, n)
        goal = obj.copy()
        goal_yaw = np.zeros(n)
        rail_s, rail_len = np.zeros(n), np.full(n, 0.2)
        ok = np.ones(n, bool)
        if family == REACH:
            goal = np.stack([0.38 + 0.27 * a, -0.22 + 0.44 * b, _uniform(rng, 0.08, 0.35, n)], 1)
            obj[:, 1] = _uniform(rng, -0.2, 0.2, n)          # a distractor block
            goal_yaw = _uniform(rng, -0.8, 0.8, n)
        elif family == PICK_PLACE:
            goal = np.stack([_uniform(rng, 0.4, 0.62, n), -0.2 + 0.4 * b, np.full(n, OBJ_HEIGHT)], 1)
            ok = np.linalg.norm(goal[:, :2] - obj[:, :2], axis=1) > 0.1
        elif family == PUSH:
            obj[:, 1] = -0.15 + 0.3 * a
            ang = -np.pi + 2 * np.pi * b
            dist = _uniform(rng, 0.08, 0.14, n)
            goal = obj + dist[:, None] * rail_dir(ang)
            goal_yaw = ang
            ok = ((goal[:, 0] > 0.36) & (goal[:, 0] < 0.68) & (np.abs(goal[:, 1]) < 0.24))
        elif family == SLIDE:
            obj_yaw = -np.pi + 2 * np.pi * b                   # rail direction
            rail_s = _uniform(rng, 0.0, 0.2, n)
            delta = _uniform(rng, 0.07, 0.14, n) * rng.choice([-1.0, 1.0], n)
            goal_s = rail_s + delta
            ok = (goal_s >= 0.0) & (goal_s <= 0.2)
            goal = obj + delta[:, None] * rail_dir(obj_yaw)
            ok &= (goal[:, 0] > 0.36) & (goal[:, 0] < 0.68) & (np.abs(goal[:, 1]) < 0.26)
        elif family == ROTATE:
            obj_yaw = _uniform(rng, -0.5, 0.5, n)
            delta = -1.4 + 2.8 * b
            ok = np.abs(delta) > 0.4
            goal_yaw = obj_yaw + delta
        else:
            raise ValueError(f"unknown task family {family}")
        ba, bb = _bins(a, b)
        held = np.zeros(n, bool)
        for ha, hb in HELD_OUT:
            held |= (ba == ha) & (bb == hb)
        ok &= held if unseen else ~held
        idx = np.flatnonzero(ok)[:count - have]
        out.append(Tasks(family=np.full(len(idx), family), obj_p=obj[idx], obj_yaw=obj_yaw[idx],
                         goal_p=goal[idx], goal_yaw=goal_yaw[idx], rail_s=rail_s[idx],
                         rail_len=rail_len[idx]))
        have += len(idx)
    return Tasks.concat(out)


def sample_starts(rng, count):
    p = np.stack([_uniform(rng, 0.38, 0.6, count), _uniform(rng, -0.2, 0.2, count),
                  _uniform(rng, 0.15, 0.32, count)], 1)
    return p, _uniform(rng, -0.8, 0.8, count)


# ---------------------------------------------------------------- scripted expert

class Plan:
    """Per-step key poses of one demonstration: positions, yaws and the gripper after each step."""

    def __init__(self, p, yaw, v, w):
        self.p, self.yaw, self.grip = [np.asarray(p, float)], [float(yaw)], []
        self.v, self.w = v, w   # peak speeds, m / step and rad / step

    def move(self, to, yaw=None, via=None):
        p0, y0 = self.p[-1], self.yaw[-1]
        to = np.asarray(to, float)
        y1 = y0 if yaw is None else y0 + float(wrap(yaw - y0))
        if via is None:
            length = np.linalg.norm(to - p0)
        else:
            u = np.linspace(0, 1, 33)[:, None]
            curve = (1 - u) ** 2 * p0 + 2 * u * (1 - u) * via + u ** 2 * to
            length = np.sum(np.linalg.norm(np.diff(curve, axis=0), axis=1))
        # minimum jerk peaks at 1.875 x the mean speed
        n = int(max(np.ceil(1.875 * length / self.v), np.ceil(1.875 * abs(y1 - y0) / self.w), 2))
        tau = np.arange(1, n + 1) / n
        s = (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)[:, None]
        pts = p0 + s * (to - p0) if via is None else (
            (1 - s) ** 2 * p0 + 2 * s * (1 - s) * np.asarray(via) + s ** 2 * to)
        g = self.grip[-1] if self.grip else OPEN
        self.p.extend(pts)
        self.yaw.extend(y0 + s[:, 0] * (y1 - y0))
        self.grip.extend([g] * n)
        return self

    def hold(self, n, grip=None):
        g = (self.grip[-1] if self.grip else OPEN) if grip is None else grip
        self.p.extend([self.p[-1]] * n)
        self.yaw.extend([self.yaw[-1]] * n)
        self.grip.extend([g] * n)
        return self


def _lifted(p, dz):
    return np.asarray(p) + np.array([0.0, 0.0, dz])


def expert_plan(rng, family, p_start, yaw_start, obj_p, obj_yaw, goal_p, goal_yaw) -> Plan:
    plan = Plan(p_start, yaw_start, v=rng.uniform(0.010, 0.016), w=rng.uniform(0.03, 0.045))

    def arc(a, b, up):
        return 0.5 * (np.asarray(a) + np.asarray(b)) + np.array([0.0, 0.0, up])

    if family == REACH:
        mid = 0.5 * (p_start + goal_p)
        side = np.cross(goal_p - p_start, [0.0, 0.0, 1.0])
        side = side / max(np.linalg.norm(side), 1e-9)
        via = mid + rng.uniform(-0.06, 0.06) * side + np.array([0, 0, rng.uniform(0.0, 0.06)])
        plan.move(goal_p, goal_yaw, via=via).hold(6)
    elif family == PICK_PLACE:
        pre = _lifted(obj_p, 0.08)
        plan.move(pre, obj_yaw, via=arc(p_start, pre, 0.04)).move(obj_p).hold(4, CLOSED)
        place = np.array([goal_p[0], goal_p[1], OBJ_HEIGHT])
        plan.move(place, via=arc(obj_p, place, rng.uniform(0.12, 0.16))).hold(3, OPEN)
        plan.move(_lifted(place, 0.06)).hold(3)
    elif family == PUSH:
        u = (goal_p - obj_p) / np.linalg.norm(goal_p - obj_p)
        behind = obj_p - u * (PUSH_RADIUS + 0.025) + np.array([0.0, 0.0, -0.01])
        yaw = float(np.arctan2(u[1], u[0]))
        yaw = float(wrap(yaw + np.pi / 2)) if abs(wrap(yaw + np.pi / 2)) < np.pi / 2 else float(
            wrap(yaw - np.pi / 2))
        plan.move(_lifted(behind, 0.08), yaw, via=arc(p_start, _lifted(behind, 0.08), 0.03))
        plan.hold(3, CLOSED).move(behind).move(goal_p - u * PUSH_RADIUS + [0.0, 0.0, -0.01])
        plan.move(_lifted(goal_p - u * PUSH_RADIUS, 0.07)).hold(3)
    elif family == SLIDE:
        yaw = float(wrap(obj_yaw + np.pi / 2))
        yaw = yaw if abs(yaw) <= np.pi / 2 else float(wrap(yaw + np.pi))
        pre = _lifted(obj_p, 0.07)
        plan.move(pre, yaw, via=arc(p_start, pre, 0.03)).move(obj_p).hold(4, CLOSED)
        plan.move(goal_p).hold(3, OPEN).move(_lifted(goal_p, 0.07)).hold(3)
    elif family == ROTATE:
        pre = _lifted(obj_p, 0.07)
        plan.move(pre, obj_yaw, via=arc(p_start, pre, 0.03)).move(obj_p).hold(4, CLOSED)
        plan.move(obj_p, obj_yaw + wrap(goal_yaw - obj_yaw)).hold(3, OPEN)
        plan.move(pre).hold(3)
    else:
        raise ValueError(f"unknown task family {family}")
    return plan


# ---------------------------------------------------------------- execution and IK check

def execute(tasks: Tasks, plans, init_p, init_R, noise=None, rng=None):
    """Track the plans in a batched world. Returns per-episode state / action lists + success.

    noise: (B,) per-demo standard deviation (scaled action units) added to the executed pose
    channels (DART-style disturbance injection: the states leave the plan, the recorded actions
    are the expert's corrections back to it, so a policy sees how to recover)."""
    B = len(tasks)
    world = World(tasks, init_p, init_R)
    L = np.array([len(p.grip) for p in plans])
    T = int(L.max())
    P = np.zeros((B, T + 1, 3))
    Y = np.zeros((B, T + 1))
    G = np.zeros((B, T))
    for i, pl in enumerate(plans):
        P[i, :L[i] + 1], Y[i, :L[i] + 1], G[i, :L[i]] = pl.p, pl.yaw, pl.grip
        P[i, L[i] + 1:], Y[i, L[i] + 1:], G[i, L[i]:] = pl.p[-1], pl.yaw[-1], pl.grip[-1]
    states = {k: np.zeros((B, T) + s) for k, s in (("ee_p", (3,)), ("ee_R", (3, 3)), ("gripper", ()),
                                                   ("obj_p", (3,)), ("obj_yaw", ()))}
    actions = np.zeros((B, T, 7))
    for t in range(T):
        for k in states:
            states[k][:, t] = getattr(world, k)
        a6 = encode(world.ee_p, world.ee_R, P[:, t + 1], yaw_down(Y[:, t + 1]))
        actions[:, t] = np.concatenate([a6, G[:, t:t + 1]], axis=1)
        executed = actions[:, t].copy()
        if noise is not None:
            executed[:, :6] += noise[:, None] * rng.normal(0.0, 1.0, (B, 6)) * ROT_AXES_NOISE
        world.step(executed, active=t < L)
    return states, actions, L, world.success(), world.ee_p.copy()


def ik_reachable(robot, positions, rotations, valid, iters_first=60, iters=5, damping=0.05):
    """Track poses (B, K, 3), (B, K, 3, 3) with damped least squares; valid (B, K) marks samples.

    Returns (B,) bool: every valid sample reached within IK_POS_TOL / IK_ROT_TOL with the joints
    inside [q_min, q_max] (the iteration clamps them there, so reaching means reachable).
    """
    B, K = valid.shape
    q = np.broadcast_to(robot.q_home, (B, robot.n)).copy()
    ok = np.ones(B, bool)
    zero = np.zeros_like(q)
    for k in range(K):
        q = ik_solve(robot, positions[:, k], rotations[:, k], q,
                     iters_first if k == 0 else iters, damping)
        lp = link_pass(robot, q, zero)
        R, p = end_effector(robot, lp)
        pe = np.linalg.norm(positions[:, k] - p, axis=1)
        oe = np.linalg.norm(orientation_error(R, rotations[:, k]), axis=1)
        ok &= ~valid[:, k] | ((pe < IK_POS_TOL) & (oe < IK_ROT_TOL))
    return ok


def ik_solve(robot, positions, rotations, q, iters, damping=0.05):
    """`iters` damped-least-squares steps from joint angles q (B, n) towards tool poses (B, 3),
    (B, 3, 3), the joints clamped to [q_min, q_max] after each -> q (B, n)."""
    zero = np.zeros_like(q)
    for _ in range(iters):
        lp = link_pass(robot, q, zero)
        R, p = end_effector(robot, lp)
        J = jacobian(robot, lp, p)
        e = np.concatenate([positions - p, orientation_error(R, rotations)], 1)
        JJt = J @ J.transpose(0, 2, 1) + damping ** 2 * np.eye(6)
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(JJt, e[..., None])[..., 0])
        q = np.clip(q + dq, robot.q_min, robot.q_max)
    return q


def targets(actions, length):
    """Corki targets of one episode: points (L, 9, 6) and grip (L, 9) (see module docstring)."""
    L = int(length)
    pad = np.zeros((N_POINTS, 7))
    pad[:, 6] = actions[L - 1, 6]
    a = np.concatenate([actions[:L], pad])
    idx = np.arange(L)[:, None] + np.arange(N_POINTS)[None, :]
    points = np.cumsum(a[idx, :6], axis=1)
    grip = (a[idx, 6] > 0).astype(float)
    return points, grip


def _generate_split(rng, robot, per_family, unseen, disturb):
    """All families at once (one batched world, one batched IK), topped up until complete."""
    kept = []
    rejected = [0, 0]           # task failed in the world, IK unreachable
    need = np.full(len(FAMILIES), per_family)
    while need.sum() > 0:
        parts, plans, p0s, y0s = [], [], [], []
        for fam in np.flatnonzero(need):
            n = int(need[fam] + max(2, need[fam] // 8))
            tasks = sample_tasks(rng, int(fam), n, unseen)
            p0, y0 = sample_starts(rng, n)
            plans += [expert_plan(rng, int(fam), p0[i], y0[i], tasks.obj_p[i], tasks.obj_yaw[i],
                                  tasks.goal_p[i], tasks.goal_yaw[i]) for i in range(n)]
            parts.append(tasks)
            p0s.append(p0)
            y0s.append(y0)
        tasks, p0 = Tasks.concat(parts), np.concatenate(p0s)
        R0 = yaw_down(np.concatenate(y0s))
        n = len(tasks)
        noise = rng.uniform(0.0, DISTURBANCE, n) if disturb else None
        states, actions, L, success, final_p = execute(tasks, plans, p0, R0, noise, rng)
        cols = np.arange(0, states["ee_p"].shape[1], IK_STRIDE)
        valid = cols[None, :] < L[:, None]
        reach = ik_reachable(robot, states["ee_p"][:, cols], states["ee_R"][:, cols], valid)
        good = success & reach
        rejected[0] += int(np.sum(~success))
        rejected[1] += int(np.sum(success & ~reach))
        take = []
        for fam in range(len(FAMILIES)):
            idx = np.flatnonzero(good & (tasks.family == fam))[:need[fam]]
            need[fam] -= len(idx)
            take.append(idx)
        take = np.concatenate(take).astype(int)
        kept.append((tasks.take(take), {k: v[take] for k, v in states.items()}, actions[take],
                     L[take], p0[take], R0[take], final_p[take]))
    return _pack(kept), rejected


def _pack(kept) -> DemoSet:
    frames = {k: [] for k in ("ee_p", "ee_R", "gripper", "obj_p", "obj_yaw", "goal_p", "goal_yaw",
                              "family", "actions", "points", "grip", "episode")}
    per_ep = {k: [] for k in ("length", "ep_family", "init_p", "init_R", "final_p", "task_obj_p",
                              "task_obj_yaw", "task_goal_p", "task_goal_yaw", "task_rail_s",
                              "task_rail_len")}
    e = 0
    for tasks, states, actions, L, p0, R0, final_p in kept:
        for i in range(len(L)):
            n = int(L[i])
            for k in ("ee_p", "ee_R", "gripper", "obj_p", "obj_yaw"):
                frames[k].append(states[k][i, :n])
            frames["goal_p"].append(np.repeat(tasks.goal_p[i][None], n, 0))
            frames["goal_yaw"].append(np.full(n, tasks.goal_yaw[i]))
            frames["family"].append(np.full(n, tasks.family[i]))
            frames["actions"].append(actions[i, :n])
            pts, grp = targets(actions[i], n)
            frames["points"].append(pts)
            frames["grip"].append(grp)
            frames["episode"].append(np.full(n, e))
            e += 1
        per_ep["length"].append(L)
        per_ep["ep_family"].append(tasks.family)
        per_ep["init_p"].append(p0)
        per_ep["init_R"].append(R0)
        per_ep["final_p"].append(final_p)
        for k in ("obj_p", "obj_yaw", "goal_p", "goal_yaw", "rail_s", "rail_len"):
            per_ep["task_" + k].append(getattr(tasks, k))
    out = {k: np.concatenate(v) for k, v in frames.items()}
    out.update({k: np.concatenate(v) for k, v in per_ep.items()})
    out["family"] = out["family"].astype(int)
    out["ep_family"] = out["ep_family"].astype(int)
    out["episode"] = out["episode"].astype(int)
    out["length"] = out["length"].astype(int)
    out["start"] = np.concatenate([[0], np.cumsum(out["length"])[:-1]]).astype(int)
    return DemoSet(**out)


def generate(seed=0, counts=None, verbose=False) -> dict:
    """{split: DemoSet}, seeded. counts: demos per family per split (DEFAULT_COUNTS)."""
    counts = dict(DEFAULT_COUNTS if counts is None else counts)
    robot = load_robot("panda")
    rng = np.random.default_rng(seed)
    out = {}
    for split in SPLITS:
        if counts.get(split, 0) <= 0:
            continue
        t = time.perf_counter()
        out[split], rejected = _generate_split(rng, robot, counts[split], split == "unseen",
                                               split in ("train", "val"))
        if verbose:
            d = out[split]
            print(f"{split:7s} {d.n_episodes:5d} demos {len(d.episode):7d} frames "
                  f"(rejected: {rejected[0]} failed, {rejected[1]} unreachable) {time.perf_counter() - t:.1f} s")
    return out


def save(path, sets: dict, seed) -> None:
    arrays = {"seed": np.array(seed)}
    for split, d in sets.items():
        for f in fields(DemoSet):
            arrays[f"{split}/{f.name}"] = getattr(d, f.name)
    np.savez_compressed(path, **arrays)


def load(path) -> dict:
    """The splits `save` wrote; ValueError naming the file for anything else (not an .npz,
    pickled data, a split's field missing, no split at all)."""
    try:
        with np.load(path) as z:
            splits = sorted({k.split("/")[0] for k in z.files if "/" in k})
            sets = {s: DemoSet(**{f.name: z[f"{s}/{f.name}"] for f in fields(DemoSet)})
                    for s in splits}
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ValueError(f"{path}: not a demos .npz of policy.data.save ({exc})") from None
    if not sets:
        raise ValueError(f"{path}: not a demos .npz of policy.data.save (no split in it)")
    return sets


def main(argv=None):
    ap = argparse.ArgumentParser(description="Generate synthetic Panda demonstrations "
                                 "(synthetic tasks, not CALVIN).")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/policy/demos.npz")
    ap.add_argument("--per-family", type=int, default=None,
                    help="train demos per family (val/test/unseen scale with it)")
    args = ap.parse_args(argv)
    counts = None
    if args.per_family:
        k = args.per_family
        counts = {"train": k, "val": max(1, k // 10), "test": max(1, k // 5), "unseen": max(1, k // 5)}
    print(f"seed {args.seed}")
    t = time.perf_counter()
    sets = generate(args.seed, counts, verbose=True)
    from pathlib import Path
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save(args.out, sets, args.seed)
    print(f"wrote {args.out} in {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
