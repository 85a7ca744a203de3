"""Closed-loop evaluation in the kinematic world (synthetic tasks, not CALVIN).

    python -m policy.evaluate --runs runs/policy [--data runs/policy/demos.npz] [--out FILE.json]

For every checkpoint RUNS/*/model.pt, on the seen (test) and unseen splits:

- single tasks: each test demonstration's start pose and task parameters, rolled out for at most
  MAX_STEPS steps: observe, predict, execute T steps open loop (skipped frames enter the LSTM
  window as the mask embedding), observe again. Success per task family; model inferences per
  episode (until success) and executed steps per inference (the frequency reduction against
  per-frame). A rollout that succeeds before the demonstration's length runs on (the policy
  keeps acting, uncounted) to that length, for the floor-free metrics. Trajectory metrics of
  the executed tool positions against the demonstration's (`trajectory_errors`), mm:
    rmse / max dist  time-aligned over the demonstration's length, the rollout frozen at its
                     success (the earlier metric). Floor: the demonstrations go on after the
                     success test is met (lift, hold), so even a perfect replay of the expert
                     scores well above 0 here (tested; about 18 mm on the sweep's data).
    rmse full        time-aligned over the demonstration's length, the rollout run on to it:
                     0 for a perfect replay.
    path             timing-free: the mean of (each executed position's distance to the
                     demonstration's polyline) and (each demonstration position's distance to
                     the executed polyline), the executed path up to the rollout's end: 0 for a
                     perfect replay, and not raised by running ahead of or behind the expert.
- sequences of 5 tasks (CALVIN style): the five families in a random order, task parameters from
  the split, each task starting where the previous one left the tool; a task that is not done
  within MAX_STEPS ends the sequence. Average completed length (0..5).

Observations carry perception noise (policy.sim.OBS_NOISE) from a seeded generator that is the
same for every model (common random numbers). Late-observation condition (cfg.obs_delay d > 0):
the observation the policy receives at step t is the one taken at step t - d (the task's first
one if earlier), while the robot keeps executing; d = 5 frames is 167 ms at 30 Hz, about the
paper's 180 ms of inference per frame. Corki-ADAP executes
adaptive_length(points, gripper, 0.5) steps of each prediction; close-loop models get one
intermediate observation per trajectory with probability 0.5 ("feedback on") or never ("off").
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from policy import data as demos
from policy.actions import CLOSED, OPEN, POS_SCALE, ROT_SCALE, points_to_actions, yaw_down
from policy.model import TrajectoryPolicy, load_checkpoint, parameter_count
from policy.sim import FAMILIES, Tasks, World
from policy.waypoints import adaptive_length

MAX_STEPS = 300
SEQUENCE_LENGTH = 5


@dataclass
class Rollout:
    """Closed-loop rollouts of a policy on the synthetic tasks: per episode success, steps,
    inferences and the tool path (for the trajectory metrics)."""
    completed: np.ndarray       # (B,) tasks completed in order
    success: np.ndarray         # (B,) first task done
    steps: np.ndarray           # (B,) steps of the first task
    inferences: np.ndarray      # (B,) model calls during the first task, until its success
    positions: np.ndarray       # (B, MAX_STEPS + 1, 3) tool positions during the first task
                                # (with run_to: on to run_to after a success), then held
    end_steps: np.ndarray       # (B,) steps the first task was rolled out for
    segments: list              # per scene: [(t0_step, p0, R0, poses (L, 3), rots (L, 3, 3))]


class Planner:
    """Turns model outputs into executable plans; holds the per-scene LSTM windows."""

    def __init__(self, model: TrajectoryPolicy, B: int, feedback: bool, rng):
        self.model, self.cfg = model, model.cfg
        W, D = self.cfg.window, self.cfg.obs_dim
        self.obs = np.zeros((B, W, D), np.float32)
        self.real = np.zeros((B, W), bool)
        self.cl_obs = np.zeros((B, W, D), np.float32)
        self.cl_flag = np.zeros((B, W), bool)
        self.filled = np.zeros(B, int)
        self.feedback = feedback and self.cfg.close_loop
        self.rng = rng
        self.pending_cl = np.zeros((B, D), np.float32)
        self.has_cl = np.zeros(B, bool)

    def reset(self, which):
        self.filled[which] = 0
        self.real[which] = False
        self.has_cl[which] = False

    def push(self, which, obs, real):
        """Append this frame's token (real observation or mask) for scenes `which`."""
        idx = np.flatnonzero(which)
        full = idx[self.filled[idx] == self.cfg.window]
        for arr in (self.obs, self.real, self.cl_obs, self.cl_flag):
            arr[full] = np.roll(arr[full], -1, axis=1)
        self.filled[full] -= 1
        pos = self.filled[idx]
        self.obs[idx, pos] = obs[idx]
        self.real[idx, pos] = real[idx]
        send = real[idx] & self.has_cl[idx]
        self.cl_obs[idx, pos] = np.where(send[:, None], self.pending_cl[idx], 0.0)
        self.cl_flag[idx, pos] = send
        self.has_cl[idx[real[idx]]] = False
        self.filled[idx] += 1

    def predict(self, idx):
        """Model call for scenes idx: (points (k, P, 6), open probability (k, P))."""
        with torch.no_grad():
            pts, logits, _ = self.model(self.obs[idx], self.real[idx],
                                        self.cl_obs[idx] if self.cfg.close_loop else None,
                                        self.cl_flag[idx] if self.cfg.close_loop else None)
        last = self.filled[idx] - 1
        rows = np.arange(len(idx))
        return pts.numpy()[rows, last], torch.sigmoid(logits).numpy()[rows, last]

    def length(self, points, grip):
        if self.cfg.variant == "baseline":
            return 1
        if self.cfg.adaptive:
            return adaptive_length(points[:, :3], grip, self.cfg.adaptive_threshold_eval)
        return self.cfg.take


def rollout(model, seq_tasks: list, init_p, init_R, seed=0, feedback=True, max_steps=MAX_STEPS,
            record_segments=False, run_to=None, executor=None) -> Rollout:
    """Roll out B scenes through the task list seq_tasks (K Tasks of B each), batched.

    run_to (B,) steps, single tasks only (K = 1): a scene that succeeds earlier keeps running
    (the policy acting as before) until run_to or max_steps; success, steps and inferences
    are those at the first success, positions go on.
    executor: None, the tool follows the actions exactly (World.step); else an object with
    plan(b, p0, R0, actions (L, 7)) (scene b's new plan from its pose now) and
    step(world, actions (B, 7), active) (carry this step out and World.move the tool to where
    it got): a robot in the loop (sim/policy_loop.py)."""
    B, K = len(seq_tasks[0]), len(seq_tasks)
    if run_to is not None and K != 1:
        raise ValueError("run_to is for single tasks (one task list)")
    run_to = np.zeros(B, int) if run_to is None else np.asarray(run_to, int)
    post = np.zeros(B, bool)     # first (only) task done, running on to run_to
    end_steps = np.zeros(B, int)
    world = World(seq_tasks[0], init_p, init_R)
    rng = np.random.default_rng(seed)            # perception noise (same for every model)
    cl_rng = np.random.default_rng(seed + 7919)  # close-loop sends
    planner = Planner(model, B, feedback, cl_rng)
    P = model.cfg.n_points
    plan = np.zeros((B, P, 7))
    plan_len = np.zeros(B, int)
    plan_pos = np.zeros(B, int)
    cl_step = np.full(B, -1)
    task = np.zeros(B, int)
    t_task = np.zeros(B, int)
    done = np.zeros(B, bool)
    completed = np.zeros(B, int)
    first_steps = np.full(B, max_steps)
    first_inf = np.zeros(B, int)
    positions = np.repeat(world.ee_p[:, None], max_steps + 1, axis=1)
    segments = [[] for _ in range(B)]
    delay = model.cfg.obs_delay
    taken = None                  # (B, delay + 1, D) observations taken, oldest first
    fresh = np.ones(B, bool)      # a task starts: no older observation of it exists
    while not np.all(done):
        active = ~done
        obs = world.observe(rng).astype(np.float32)
        if delay:
            if taken is None:
                taken = np.repeat(obs[:, None], delay + 1, axis=1)
            taken[active] = np.roll(taken[active], -1, axis=1)
            taken[active, -1] = obs[active]
            taken[fresh] = obs[fresh][:, None]
            fresh[:] = False
            obs = taken[:, 0].copy()
        need = active & (plan_pos >= plan_len)
        # a close-loop feature: the observation at the chosen intermediate step of the plan
        grab = active & (plan_pos == cl_step) & ~need
        planner.pending_cl[grab] = obs[grab]
        planner.has_cl[grab] = True
        planner.push(active, obs, need)
        idx = np.flatnonzero(need)
        if len(idx):
            pts, grip = planner.predict(idx)
            steps6 = points_to_actions(pts)
            for j, b in enumerate(idx):
                L = planner.length(pts[j], grip[j])
                plan[b, :L, :6] = steps6[j, :L]
                plan[b, :L, 6] = np.where(grip[j, :L] > 0.5, OPEN, CLOSED)
                plan_len[b], plan_pos[b] = L, 0
                if executor is not None:
                    executor.plan(b, world.ee_p[b], world.ee_R[b], plan[b, :L])
                cl_step[b] = (int(cl_rng.integers(1, L)) if planner.feedback and L >= 2
                              and cl_rng.random() < 0.5 else -1)
                if task[b] == 0 and not post[b]:
                    first_inf[b] += 1
                if record_segments and task[b] == 0:
                    segments[b].append([int(t_task[b]), world.ee_p[b].copy(), world.ee_R[b].copy(),
                                        [], []])
        act = plan[np.arange(B), np.minimum(plan_pos, P - 1)]
        if executor is None:
            world.step(act, active=active)
        else:
            executor.step(world, act, active)
        plan_pos[active] += 1
        t_task[active] += 1
        if record_segments:
            for b in np.flatnonzero(active & (task == 0)):
                segments[b][-1][3].append(world.ee_p[b].copy())
                segments[b][-1][4].append(world.ee_R[b].copy())
        first = active & (task == 0)
        positions[first, np.minimum(t_task[first], max_steps)] = world.ee_p[first]
        ok = world.success() & active & ~post
        timeout = active & ~ok & (t_task >= max_steps)
        first_steps[ok & (task == 0)] = t_task[ok & (task == 0)]
        completed[ok] += 1
        nxt = ok & (task + 1 < K)
        last = ok & (task + 1 >= K)
        post |= last & (t_task < run_to)
        finished = timeout | (last & ~post) | (post & (t_task >= run_to))
        done |= finished
        for b in np.flatnonzero(first & (finished | nxt)):
            positions[b, t_task[b]:] = world.ee_p[b]
            end_steps[b] = t_task[b]
        if np.any(nxt):
            task[nxt] += 1
            for k in np.unique(task[nxt]):
                sel = nxt & (task == k)
                world.set_tasks(sel, seq_tasks[k].take(np.flatnonzero(sel)))
            planner.reset(nxt)
            fresh |= nxt
            plan_len[nxt] = plan_pos[nxt] = 0
            t_task[nxt] = 0
    return Rollout(completed=completed, success=completed >= 1, steps=first_steps,
                   inferences=first_inf, positions=positions, end_steps=end_steps,
                   segments=segments)


def _point_polyline(points, line):
    """(N,) distance of each of points (N, 3) to the polyline through line (M, 3)."""
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    ab2 = np.einsum("mi,mi->m", ab, ab)
    ap = points[:, None, :] - a[None]
    t = np.clip(np.einsum("nmi,mi->nm", ap, ab) / np.where(ab2 > 0, ab2, 1.0), 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab[None], axis=2)
    return d.min(axis=1)


def path_distance(executed, demo):
    """Timing-free path distance: mean of the executed points' distances to the demonstration's
    polyline and the demonstration points' distances to the executed polyline (units of the
    inputs)."""
    return 0.5 * (np.mean(_point_polyline(executed, demo)) + np.mean(_point_polyline(demo, executed)))


def trajectory_errors(positions, ds: demos.DemoSet, success_steps, end_steps, episodes=None):
    """Per-episode metrics (mm) of rollout positions vs the demonstrations (module docstring):
    {"rmse", "max", "rmse_full", "path"}. positions (E, >= 1 + steps, 3) as recorded by rollout
    (with run_to = the demonstrations' lengths); success_steps (E,) the step of each episode's
    success (>= the horizon: none); end_steps (E,) the steps each was rolled out for.
    episodes (E,): the demonstrations of ds the rows are (default: all of them, in order)."""
    episodes = np.arange(ds.n_episodes) if episodes is None else np.asarray(episodes)
    E = len(episodes)
    out = {k: np.zeros(E) for k in ("rmse", "max", "rmse_full", "path")}
    for row, e in enumerate(episodes):
        gt = ds.trajectory(e)
        run = positions[row, :len(gt)]
        s = int(success_steps[row])
        held = run.copy()
        if s + 1 < len(held):
            held[s + 1:] = positions[row, s]
        d = np.linalg.norm(held - gt, axis=1) * 1e3
        out["rmse"][row], out["max"][row] = np.sqrt(np.mean(d ** 2)), d.max()
        out["rmse_full"][row] = np.sqrt(np.mean(np.sum((run - gt) ** 2, axis=1))) * 1e3
        out["path"][row] = path_distance(positions[row, :int(end_steps[row]) + 1], gt) * 1e3
    return out


def expert_replay(ds: demos.DemoSet):
    """Execute every demonstration's own actions in the world, recorded as a rollout with
    run_to = length records them: (positions (E, MAX_STEPS + 1, 3), success_steps,
    end_steps). A perfect policy: its trajectory_errors are the metrics' floors."""
    E, T = ds.n_episodes, int(ds.length.max())
    world = World(ds.tasks(), ds.init_p, ds.init_R)
    positions = np.repeat(world.ee_p[:, None], max(MAX_STEPS, T) + 1, axis=1)
    success = np.full(E, MAX_STEPS)
    for t in range(T):
        live = t < ds.length
        frame = ds.start + np.minimum(t, ds.length - 1)
        world.step(ds.actions[frame], active=live)
        positions[live, t + 1:] = world.ee_p[live][:, None]
        new = live & world.success() & (success == MAX_STEPS)
        success[new] = t + 1
    return positions, success, np.maximum(ds.length, np.minimum(success, MAX_STEPS))


def sequence_tasks(split_unseen: bool, count: int, seed: int):
    rng = np.random.default_rng(seed)
    order = np.stack([rng.permutation(len(FAMILIES)) for _ in range(count)])
    seq = []
    for k in range(SEQUENCE_LENGTH):
        parts = [demos.sample_tasks(rng, int(f), 1, split_unseen) for f in order[:, k]]
        seq.append(Tasks.concat(parts))
    p0, y0 = demos.sample_starts(rng, count)
    return seq, p0, yaw_down(y0)


def evaluate_model(model, sets: dict, sequences=50, seed=0, feedback=True, keep_positions=False):
    """Metrics dict for one model on the test (seen) and unseen splits."""
    out = {"name": model.cfg.name + ("" if not model.cfg.close_loop else
                                     (" feedback on" if feedback else " feedback off")),
           "parameters": parameter_count(model)}
    for split, key in (("test", "seen"), ("unseen", "unseen")):
        ds = sets[split]
        t = time.perf_counter()
        r = rollout(model, [ds.tasks()], ds.init_p, ds.init_R, seed=seed, feedback=feedback,
                    run_to=ds.length)
        err = trajectory_errors(r.positions, ds, np.where(r.success, r.steps, MAX_STEPS),
                                r.end_steps)
        seq, p0, R0 = sequence_tasks(split == "unseen", sequences, seed + 1)
        rs = rollout(model, seq, p0, R0, seed=seed + 2, feedback=feedback)
        m = {
            "success": float(np.mean(r.success)),
            "success_per_task": {FAMILIES[f]: float(np.mean(r.success[ds.ep_family == f]))
                                 for f in range(len(FAMILIES))},
            "avg_len": float(np.mean(rs.completed)),
            "rmse_mm": float(np.mean(err["rmse"])),
            "max_dist_mm": float(np.mean(err["max"])),
            "rmse_full_mm": float(np.mean(err["rmse_full"])),
            "path_mm": float(np.mean(err["path"])),
            "inferences": float(np.mean(r.inferences)),
            "steps": float(np.mean(r.steps)),
            "steps_per_inference": float(np.sum(np.minimum(r.steps, MAX_STEPS)) / np.sum(r.inferences)),
            "episodes": int(ds.n_episodes),
            "sequences": int(sequences),
            "seconds": time.perf_counter() - t,
        }
        if keep_positions:
            m["positions"] = r.positions
        out[key] = m
    return out


CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")


def open_loop_step_error(model, ds: demos.DemoSet):
    """Teacher-forced first-step error on the demonstrations' own (noise-free) frames: the first
    predicted step against the expert's, over every action channel. Windows are the last 12
    frames at every frame t >= 11; the real / skipped pattern is the variant's (every frame for
    the baseline and Corki-1, every T-th ending at t for Corki-T; Corki-ADAP uses T = 5); with
    obs_delay d each frame's observation is that of d frames earlier (clamped to the episode).
    Returns {"position": {family: RMS of the 3-D step error, mm}, "channels": {x, y, z: RMS mm;
    roll, pitch, yaw: RMS mrad; gripper: % of frames whose predicted state (open probability
    > 0.5) differs from the expert's}}, all families pooled for the channels. Separates how well
    a model imitates single steps from how it fares in closed loop."""
    cfg = model.cfg
    obs = ds.observations().astype(np.float32)
    T = 1 if cfg.variant == "baseline" else (5 if cfg.adaptive else cfg.take)
    real = ((cfg.window - 1 - np.arange(cfg.window)) % T == 0)
    scale = np.array([POS_SCALE] * 3 + [ROT_SCALE] * 3)
    err = {f: [] for f in range(len(FAMILIES))}
    sq, grip_wrong = [], []
    for e in range(ds.n_episodes):
        s, L = ds.start[e], ds.length[e]
        if L < cfg.window:
            continue
        frames = np.arange(cfg.window - 1, L)[:, None] + np.arange(1 - cfg.window, 1)[None, :]
        win = obs[s + np.maximum(frames - cfg.obs_delay, 0)]
        with torch.no_grad():
            pts, logits, _ = model(win, np.broadcast_to(real, win.shape[:2]).copy())
        step = pts[:, -1, 0, :].numpy() / scale
        gt = ds.actions[s + cfg.window - 1:s + L]
        d = step - gt[:, :6] / scale
        err[int(ds.ep_family[e])].append(np.sum(d[:, :3] ** 2, axis=1))
        sq.append(d ** 2)
        grip_wrong.append((logits[:, -1, 0].numpy() > 0) != (gt[:, 6] > 0))
    sq = np.concatenate(sq)
    rms = np.sqrt(sq.mean(axis=0)) * 1e3                   # mm, mrad
    channels = {c: float(v) for c, v in zip(CHANNELS[:6], rms)}
    channels["gripper"] = float(np.mean(np.concatenate(grip_wrong)) * 100)
    return {"position": {FAMILIES[f]: float(np.sqrt(np.mean(np.concatenate(v))) * 1e3)
                         for f, v in err.items()},
            "channels": channels}


def open_loop_table(rows) -> str:
    """rows: [(name, open_loop_step_error result)] -> markdown table."""
    head = ("| policy | " + " | ".join(f"{f} mm" for f in FAMILIES) + " | x mm | y mm | z mm | "
            "roll mrad | pitch mrad | yaw mrad | gripper % wrong |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, e in rows:
        out.append(f"| {name} | " + " | ".join(f"{e['position'][f]:.2f}" for f in FAMILIES) +
                   " | " + " | ".join(f"{e['channels'][c]:.2f}" for c in CHANNELS) + " |")
    return "\n".join(out)


def gripper_probe(model, ds: demos.DemoSet, family: int, seed=0, last=60):
    """Why a pick_place rollout fails: single-task rollouts of the family's episodes, recording
    every prediction's open probabilities. For the failing episodes: how many still hold the
    block at the end, and the median over them of the largest open probability, over their last
    `last` inferences, for the next step (point 1) and for the third step (point 3)."""
    idx = np.flatnonzero(ds.ep_family == family)
    hist = [[] for _ in idx]
    planner_predict = Planner.predict

    def predict(self, which):
        pts, grip = planner_predict(self, which)
        for j, b in enumerate(which):
            hist[b].append(grip[j].copy())
        return pts, grip
    Planner.predict = predict
    try:
        r = rollout(model, [ds.tasks(idx)], ds.init_p[idx], ds.init_R[idx], seed=seed)
    finally:
        Planner.predict = planner_predict
    fail = np.flatnonzero(~r.success)
    p_next = [np.max(np.array(hist[b])[-last:, 0]) for b in fail]
    p_third = [np.max(np.array(hist[b])[-last:, min(2, model.cfg.outputs - 1)]) for b in fail]
    return {"episodes": len(idx), "failures": len(fail),
            "p_open_next_max_median": float(np.median(p_next)) if len(fail) else float("nan"),
            "p_open_third_max_median": float(np.median(p_third)) if len(fail) else float("nan")}


def find_checkpoints(runs):
    return sorted(Path(runs).glob("*/model.pt"))


def table(results) -> str:
    """Markdown table of evaluate_model results."""
    head = ("| policy | params | split | success | " + " | ".join(FAMILIES) +
            " | avg len (5) | RMSE time-aligned, frozen at success mm | max dist mm | "
            "RMSE run on to demo length mm | path distance mm | inferences / episode | "
            "steps / inference |")
    sep = "|" + "---|" * (head.count("|") - 1)
    rows = [head, sep]
    for res in results:
        for key in ("seen", "unseen"):
            m = res[key]
            rows.append(f"| {res['name']} | {res.get('parameters', '-')} | {key} | "
                        f"{m['success']:.2f} | " +
                        " | ".join(f"{m['success_per_task'][f]:.2f}" for f in FAMILIES) +
                        f" | {m['avg_len']:.2f} | {m['rmse_mm']:.1f} | {m['max_dist_mm']:.1f} | "
                        f"{m['rmse_full_mm']:.1f} | {m['path_mm']:.1f} | "
                        f"{m['inferences']:.1f} | {m['steps_per_inference']:.2f} |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="runs/policy/sweep", help="directory of RUN/model.pt checkpoints")
    ap.add_argument("--data", default="runs/policy/sweep/demos.npz",
                    help="demos .npz (generated from --data-seed and saved there if missing)")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--sequences", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write results JSON here")
    ap.add_argument("--open-loop", action="store_true",
                    help="only the teacher-forced first-step error (test split), every channel")
    ap.add_argument("--gripper-probe", action="store_true",
                    help="only: pick_place failures on the test split and the open probabilities "
                         "predicted for the next and the third step (gripper_probe)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from policy.train import load_sets
    ckpts = find_checkpoints(args.runs)
    if not ckpts:
        raise SystemExit(f"no checkpoints under {args.runs}/*/model.pt")
    try:
        sets = load_sets(args.data, args.data_seed)
        for path in ckpts:
            load_checkpoint(path)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}")
    print(f"evaluation seed {args.seed} (synthetic tasks, not CALVIN)")
    if args.open_loop:
        rows = []
        for path in ckpts:
            model, _ = load_checkpoint(path)
            rows.append((model.cfg.name, open_loop_step_error(model, sets["test"])))
        print(open_loop_table(rows))
        return
    if args.gripper_probe:
        from policy.sim import PICK_PLACE
        print("| policy | pick_place episodes | failures | median max p(open) next step | "
              "median max p(open) third step |\n|---|---|---|---|---|")
        for path in ckpts:
            model, _ = load_checkpoint(path)
            g = gripper_probe(model, sets["test"], PICK_PLACE, args.seed)
            print(f"| {model.cfg.name} | {g['episodes']} | {g['failures']} | "
                  f"{g['p_open_next_max_median']:.2f} | {g['p_open_third_max_median']:.2f} |")
        return
    results = []
    for path in ckpts:
        model, _ = load_checkpoint(path)
        modes = (True, False) if model.cfg.close_loop else (True,)
        for fb in modes:
            results.append(evaluate_model(model, sets, args.sequences, args.seed, fb))
            print(f"{path.parent.name}: {results[-1]['name']} done")
    print(table(results))
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
