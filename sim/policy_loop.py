"""The policy in the loop: a trained policy's trajectories executed by the controller on the
MuJoCo plant, observations at the policy rate, control at 1 kHz (synthetic tasks, not CALVIN).

    python -m sim.policy_loop --checkpoint RUN/model.pt [--data DEMOS.npz] [--split test|unseen]
        [--per-family N | --episode I] [--robot NAME_OR_URDF] [--controller golden|fixed]
        [--plant exact|mismatch] [--law paper|joint-bias] [--kp KP --kv KV] [--kn KN]
        [--damping D] [--gate on|off --threshold T] [--rate HZ] [--seed S]
        [--out OUT.json] [--record DIR]

What runs (policy.evaluate.rollout with a PlantExecutor in place of the kinematic world's own
motion): each scene starts at rest at q0, the damped-least-squares IK solution of its
demonstration's start pose (policy.data.ik_solve from q_home), and the world's tool is the
plant's. At every 30 Hz frame the policy observes the world; when its plan is used up it
predicts, and the part it executes (policy.evaluate.Planner.length steps) becomes one
golden.trajectory segment from the tool's pose now through the plan's poses at the ticks of the
frames to come (golden.trajectory.fit_segment: a cubic, or the lower degree one or two
waypoints determine). The controller tracks it at the control rate on the plant (sim/plant.py,
RK4); at the next frame the world takes the plant's tool pose (forward kinematics) and the plan
step's gripper command, and its objects follow (policy.sim.World.move). Success, inferences and
the trajectory metrics are policy.evaluate's, against the same demonstrations.

Beside each run: the same scenes in the kinematic world (the tool exactly where the actions
say, policy.evaluate's figures), from the same start pose and perception noise, so the two
differ only by the robot's dynamics and its controller.

The null-space damping defaults to Kn = 10 N m s/rad (sim.closed_loop's default is 0): a
scene runs up to 10 s and every new plan is a velocity step, and with Kn = 0 the 7-DoF arm's
self-motion gathers speed until joints pass their velocity limits (measured: Corki-1, unseen
scene 80, joint 3 at 11.75 rad/s after 9 s, its limit 2.175; docs/RESULTS.md).

Controllers: golden (float TS-CTC, clamped) and fixed (the accelerator's bit-accurate model,
with its gate). The RTL is bit-exact with fixed on any segment sequence (sim.closed_loop,
tests/test_closed_loop.py), and here the segments are a function of the plant's path alone, so
replaying a recorded episode's segments (--record: DIR/<split>_<episode>.npz holds segments and
q0) through `python -m sim.closed_loop --controller rtl --segments ... --q0 ...` reproduces it
on the RTL; a policy inside the cocotb process is not offered.

OUT.json: per split, for the plant and the kinematic world: success (all, per family),
inferences and steps per inference, the trajectory metrics (mm); for the plant also the
controller's tracking error (tool vs its own target, mm / mrad), the largest |dq| (rad/s and
as a fraction of its URDF limit), the share of ticks with a joint over its velocity limit (the
plant does not stop it), the largest |tau| / effort limit, flags raised, skips per group, and the tool's lowest height (the world
lifts a tool below its table). A bad option or file gives one line on stderr and exit 2.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from golden.trajectory import WIDTH, fit_segment, save_segments
from policy.actions import RATE_HZ, apply
from policy.sim import FAMILIES, TABLE_Z
from sim.closed_loop import (Episode, FixedController, GoldenController, Record,
                             check_nonnegative, flag_text, metrics)

CONTROLLERS = {"golden": GoldenController, "fixed": FixedController}
IK_ITERS = (60, 0.05), (40, 1e-4)     # (steps, damping): converge, then refine without bias
IK_TOL = 1e-6                         # m and rad: q0 must put the tool on the start pose


def run_now(coro):
    """The value of a controller coroutine that never waits (golden, fixed): no event loop."""
    try:
        coro.send(None)
    except StopIteration as done:
        return done.value
    coro.close()
    raise RuntimeError("the controller waited for an event: it needs the cocotb loop")


def start_angles(robot, p, R):
    """q0 (B, n) putting the tool on poses p (B, 3), R (B, 3, 3) inside the joint limits;
    ValueError naming the first pose the IK cannot reach within IK_TOL."""
    from golden.tsctc import orientation_error, pose
    from policy.data import ik_solve
    q = np.broadcast_to(robot.q_home, (len(p), robot.n)).copy()
    for iters, damping in IK_ITERS:
        q = ik_solve(robot, p, R, q, iters, damping)
    pe, Re = pose(robot, q)
    err = np.maximum(np.linalg.norm(pe - p, axis=1),
                     np.linalg.norm(orientation_error(Re, R), axis=1))
    if np.any(err > IK_TOL):
        b = int(np.argmax(err > IK_TOL))
        raise ValueError(f"{robot.name} cannot reach start pose {b} (p = {np.round(p[b], 4)}): "
                         f"IK error {err[b]:.2e}")
    return q


@dataclass
class _Scene:
    """One scene's robot: its plant, controller, frame count, segments and per-tick record."""
    plant: object
    controller: object
    frame: int = 0
    segments: list = field(default_factory=list)
    record: Record = field(default_factory=Record)


class PlantExecutor:
    """Carries a policy's plans out on one MuJoCo plant per scene (policy.evaluate.rollout's
    `executor`).

    plan(b, p0, R0, actions (L, 7)): scene b's new plan, from its tool pose now, becomes one
        segment over the ticks of its next L frames, loaded into the scene's controller.
    step(world, actions (B, 7), active): each active scene's controller and plant run the
        ticks of one frame (frame f covers ticks ceil(f rate / 30) .. ceil((f + 1) rate / 30) - 1,
        exact fractions), then World.move puts the world's tool on the plant's.
    The settings (controller, plant, law, gains, gate, rate) are `ep`'s (sim.closed_loop.Episode,
    its segments unused); q0 (B, n) the start angles.
    """

    def __init__(self, robot, ep: Episode, q0):
        from sim.plant import Plant
        self.robot, self.ep = robot, ep
        self.ticks_per_frame = Fraction(ep.rate) / Fraction(RATE_HZ)
        self.scenes = []
        for q in np.atleast_2d(q0):
            plant = Plant(robot, ep.plant, ep.period)
            plant.reset(q)
            self.scenes.append(_Scene(plant, CONTROLLERS[ep.controller](robot, ep)))

    def tick_of(self, frame: int) -> int:
        """The first control tick at or after frame `frame`'s time."""
        return math.ceil(frame * self.ticks_per_frame)

    def plan(self, b, p0, R0, actions):
        sc = self.scenes[b]
        poses, rots, p, R = [], [], np.array(p0, float), np.array(R0, float)
        for a in actions:                  # where the kinematic world would put the tool
            p, R = apply(p, R, a[:6])
            p[2] = max(p[2], TABLE_Z)
            poses.append(p)
            rots.append(R)
        ticks = np.array([self.tick_of(sc.frame + i) for i in range(len(actions) + 1)])
        times = (ticks[1:] - ticks[0]) * self.ep.period
        seg = fit_segment(ticks[0] * self.ep.period, times[-1], np.array(p0, float),
                          np.array(R0, float), times, np.array(poses), np.array(rots))
        sc.segments.append(seg)
        run_now(sc.controller.load(sc.controller.add_segment(seg)))

    def step(self, world, actions, active):
        from golden.tsctc import pose
        live = [self.scenes[b] for b in np.flatnonzero(active)]
        frames = {sc.frame for sc in live}
        if len(frames) > 1:               # rollout steps every live scene each frame
            raise RuntimeError(f"scenes at different frames {sorted(frames)}")
        ticks = range(self.tick_of(live[0].frame), self.tick_of(live[0].frame + 1)) if live else ()
        for k in ticks:
            states = [(sc.plant.q, sc.plant.dq) for sc in live]
            for sc, (q, dq), out in zip(live, states, self._control(live, states, k)):
                sc.plant.step(out.tau)
                sc.record.add(q, dq, out)
        p, R = world.ee_p.copy(), world.ee_R.copy()
        for b in np.flatnonzero(active):
            self.scenes[b].frame += 1
            p[b], R[b] = pose(self.robot, self.scenes[b].plant.q)
        world.move(p, R, actions[:, 6], active)

    def _control(self, live, states, k) -> list:
        """Each live scene's StepOut at tick k. The float controller runs the scenes as one
        batch (golden.tsctc is batched; its cost is per call, not per state); the fixed one
        steps each scene's model with its own carried state."""
        if self.ep.controller != "golden":
            return [run_now(sc.controller.step(q, dq, k)) for sc, (q, dq) in zip(live, states)]
        from golden.tsctc import control
        ep = self.ep
        targets = [sc.controller.setpoint(k) for sc in live]
        tau = control(self.robot, np.array([q for q, _ in states]),
                      np.array([dq for _, dq in states]),
                      *(np.array(col) for col in zip(*targets)), ep.kp, ep.kv, ep.damping,
                      ep.kn, ep.law)
        return [sc.controller.finish(t, target) for sc, t, target in zip(live, tau, targets)]

    def result(self, b) -> dict:
        """Scene b's per-tick arrays in sim.closed_loop's OUT.npz layout (with the tool pose)."""
        return self.scenes[b].record.arrays(self.robot, self.ep.period)


def evaluate_split(model, ds, episodes, robot, ep: Episode, seed=0, progress=False,
                   max_steps=None):
    """The scenes `episodes` of DemoSet ds on the plant and in the kinematic world, each for at
    most max_steps frames (default policy.evaluate.MAX_STEPS) -> ({"plant": metrics,
    "kinematic": metrics, "episodes": [...]}, executor, (kinematic, plant) rollouts)."""
    from golden.tsctc import pose
    from policy.evaluate import MAX_STEPS, rollout
    max_steps = MAX_STEPS if max_steps is None else int(max_steps)
    idx = np.asarray(episodes)
    q0 = start_angles(robot, ds.init_p[idx], ds.init_R[idx])
    p0, R0 = pose(robot, q0)
    tasks, run_to = [ds.tasks(idx)], ds.length[idx]
    t = time.perf_counter()
    kin = rollout(model, tasks, p0, R0, seed=seed, run_to=run_to, max_steps=max_steps)
    t_kin = time.perf_counter() - t
    ex = PlantExecutor(robot, ep, q0)
    if progress:
        ex = _Progress(ex)
    t = time.perf_counter()
    dyn = rollout(model, tasks, p0, R0, seed=seed, run_to=run_to, max_steps=max_steps,
                  executor=ex)
    t_dyn = time.perf_counter() - t
    ex = getattr(ex, "inner", ex)
    out = {"kinematic": _policy_metrics(kin, ds, idx, max_steps) | {"seconds": t_kin},
           "plant": _policy_metrics(dyn, ds, idx, max_steps) | {"seconds": t_dyn}
           | _tracking(robot, ex)}
    out["episodes"] = [int(e) for e in idx]
    return out, ex, (kin, dyn)


def _policy_metrics(r, ds, idx, max_steps) -> dict:
    from policy.evaluate import trajectory_errors
    fam = ds.ep_family[idx]
    if r.positions.shape[1] > ds.length[idx].max():
        err = trajectory_errors(r.positions, ds, np.where(r.success, r.steps, max_steps),
                                r.end_steps, episodes=idx)
    else:                                 # cut shorter than a demonstration: no comparison
        err = {k: np.full(len(idx), np.nan) for k in ("rmse", "max", "rmse_full", "path")}
    return {"success": float(np.mean(r.success)),
            "success_per_task": {FAMILIES[f]: float(np.mean(r.success[fam == f]))
                                 for f in range(len(FAMILIES)) if np.any(fam == f)},
            "success_by_episode": [bool(s) for s in r.success],
            "inferences": float(np.mean(r.inferences)),
            "steps_per_inference": float(np.sum(np.minimum(r.steps, max_steps))
                                         / max(1, np.sum(r.inferences))),
            **{f"{k}_mm": float(np.mean(v)) for k, v in
               (("rmse", err["rmse"]), ("max_dist", err["max"]),
                ("rmse_full", err["rmse_full"]), ("path", err["path"]))}}


def _tracking(robot, ex: PlantExecutor) -> dict:
    """The controller's side over every tick of every scene: tracking, effort, flags, skips."""
    res = [ex.result(b) for b in range(len(ex.scenes))]
    cat = {k: np.concatenate([r[k] for r in res]) for k in ("p", "p_d", "R", "R_d", "updated",
                                                            "flags", "dq", "tau", "q")}
    m = metrics(cat)
    return {"ticks": int(len(cat["q"])),
            "tracking_pos_rmse_mm": m["pos_rmse_mm"], "tracking_pos_max_mm": m["pos_max_mm"],
            "tracking_ori_rmse_mrad": m["ori_rmse_mrad"],
            "tracking_ori_max_mrad": m["ori_max_mrad"],
            "max_abs_dq": float(np.abs(cat["dq"]).max()),
            "max_dq_over_limit": float(np.max(np.abs(cat["dq"]) / robot.dq_max)),
            "ticks_over_dq_limit": float(np.mean(np.any(np.abs(cat["dq"]) > robot.dq_max, 1))),
            "max_tau_over_limit": float(np.max(np.abs(cat["tau"]) / robot.tau_max)),
            "flags": m["flags"], "skipped": m["skipped"],
            "lowest_tool_z_m": float(cat["p"][:, 2].min())}


class _Progress:
    """A PlantExecutor wrapper that advances a tqdm bar by the frames executed."""

    def __init__(self, inner):
        from tqdm import tqdm
        self.inner = inner
        self.bar = tqdm(desc="frames on the plant", unit="frame", file=sys.stderr,
                        disable=None)      # no bar when stderr is not a terminal

    def plan(self, *a):
        self.inner.plan(*a)

    def step(self, world, actions, active):
        self.inner.step(world, actions, active)
        self.bar.update(int(np.count_nonzero(active)))


def record(ex: PlantExecutor, directory, split, episodes) -> list:
    """Write each scene's per-tick arrays, segments and q0 to DIR/<split>_<episode>.npz (the
    segments in docs/TRAJECTORY.md layout, so sim.closed_loop can replay them) -> the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for b, e in enumerate(episodes):
        res = ex.result(b)
        path = d / f"{split}_{e}.npz"
        segs = np.array([s.to_array() for s in ex.scenes[b].segments]).reshape(-1, WIDTH)
        np.savez(path, **res, segments=segs, q0=res["q"][0])
        save_segments(d / f"{split}_{e}_segments.npz", ex.scenes[b].segments)
        paths.append(path)
    return paths


def plot_scene(ex: PlantExecutor, b: int, title: str, path) -> None:
    """Figure of scene b: the tool's position on the plant against the controller's target
    (per axis, over time), and the tracking error, with a mark at each new plan."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    res = ex.result(b)
    t = res["t"]
    fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, axis in enumerate("xyz"):
        line, = ax.plot(t, res["p"][:, i], label=f"tool {axis} (plant)")
        ax.plot(t, res["p_d"][:, i], "--", color=line.get_color(), label=f"target {axis}")
    err = np.linalg.norm(res["p"] - res["p_d"], axis=1) * 1e3
    ax_err.plot(t, err, color="k", lw=0.8)
    for seg in ex.scenes[b].segments:
        ax_err.axvline(seg.t0, color="0.8", lw=0.5, zorder=0)
    ax.set_ylabel("position (m)")
    ax.legend(ncol=3, fontsize=7)
    ax_err.set_ylabel("|tool - target| (mm)")
    ax_err.set_xlabel("time (s); grey: a new plan (segment) starts")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def replay_command(path, args) -> str:
    """The sim.closed_loop command line that replays a recorded scene (q0 to the last bit)."""
    q0 = ",".join(repr(float(x)) for x in np.load(path)["q0"])
    seg = Path(path).with_name(Path(path).stem + "_segments.npz")
    opts = (f"--law {args.law} --kp {args.kp!r} --kv {args.kv!r} --kn {args.kn!r} "
            f"--damping {args.damping!r} --rate {args.rate!r} --plant {args.plant}"
            + (f" --gate on --threshold {args.threshold!r}" if args.gate == "on" else ""))
    if args.ee_frame:
        opts += f" --ee-frame {args.ee_frame}"
    return (f"python -m sim.closed_loop --robot {args.robot} --segments {seg} --q0 {q0} "
            f"{opts} --controller {args.controller} --out REPLAY.npz")


def choose_episodes(ds, per_family=None, episode=None):
    """The first `per_family` demonstrations of each family (in the split's order), or one."""
    if episode is not None:
        if not 0 <= episode < ds.n_episodes:
            raise ValueError(f"--episode must be in 0..{ds.n_episodes - 1}, got {episode}")
        return np.array([episode])
    picks = [np.flatnonzero(ds.ep_family == f)[:per_family] for f in np.unique(ds.ep_family)]
    return np.sort(np.concatenate(picks))


def report(name, split, res) -> str:
    d, k = res["plant"], res["kinematic"]
    fl = flag_text(d["flags"])
    return (f"{name} on {split} ({len(res['episodes'])} scenes)\n"
            f"  success: plant {d['success']:.2f}, kinematic {k['success']:.2f}\n"
            f"  steps / inference: plant {d['steps_per_inference']:.2f}, kinematic "
            f"{k['steps_per_inference']:.2f}\n"
            f"  path distance to the demonstration: plant {d['path_mm']:.2f} mm, kinematic "
            f"{k['path_mm']:.2f} mm\n"
            f"  controller tracking: RMSE {d['tracking_pos_rmse_mm']:.4f} mm (max "
            f"{d['tracking_pos_max_mm']:.3f}), {d['tracking_ori_rmse_mrad']:.4f} mrad; max |dq| "
            f"{d['max_abs_dq']:.3f} rad/s ({d['max_dq_over_limit']:.2f} of its limit, "
            f"{100 * d['ticks_over_dq_limit']:.1f} % of ticks over one); max |tau| / limit "
            f"{d['max_tau_over_limit']:.3f}; flags: {fl}")


LOOP_SECTION = "## Closed loop (`sim/closed_loop.py`, MuJoCo plant)"


def checkpoints(path) -> list:
    """A checkpoint file, or every RUN/model.pt under a sweep directory (policy.sweep's order)."""
    from policy.evaluate import find_checkpoints
    from policy.sweep import VARIANTS
    p = Path(path)
    if not p.is_dir():
        return [p]
    found = find_checkpoints(p)
    if not found:
        raise ValueError(f"{p} holds no */model.pt")
    order = list(VARIANTS)
    return sorted(found, key=lambda c: (order.index(c.parent.name) if c.parent.name in order
                                        else len(order), c.parent.name))


def table(results) -> str:
    """Markdown: one row per policy and split, the plant beside the kinematic world."""
    out = ["| policy | split | scenes | success kinematic / plant | per family (plant) | "
           "steps / inference kin. / plant | path mm kin. / plant | RMSE run-on mm kin. / "
           "plant | tracking RMSE / max mm | max abs dq / limit | ticks over a dq limit | "
           "max tau / limit | flags |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        for split in ("test", "unseen"):
            if split not in r:
                continue
            k, d = r[split]["kinematic"], r[split]["plant"]
            fam = " ".join(f"{v:.2f}" for v in d["success_per_task"].values())
            fl = flag_text(d["flags"])
            out.append(
                f"| {r['name']} | {'seen' if split == 'test' else split} | "
                f"{len(r[split]['episodes'])} | {k['success']:.2f} / {d['success']:.2f} | {fam} | "
                f"{k['steps_per_inference']:.2f} / {d['steps_per_inference']:.2f} | "
                f"{k['path_mm']:.1f} / {d['path_mm']:.1f} | "
                f"{k['rmse_full_mm']:.1f} / {d['rmse_full_mm']:.1f} | "
                f"{d['tracking_pos_rmse_mm']:.3f} / {d['tracking_pos_max_mm']:.2f} | "
                f"{d['max_dq_over_limit']:.2f} | {100 * d['ticks_over_dq_limit']:.1f} % | "
                f"{d['max_tau_over_limit']:.2f} | {fl} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.policy_loop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True,
                    help="RUN/model.pt, or a sweep directory: every RUN/model.pt in it")
    ap.add_argument("--data", default="runs/policy/sweep/demos.npz")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--split", default="test", choices=("test", "unseen", "both"))
    ap.add_argument("--per-family", type=int, default=4)
    ap.add_argument("--episode", type=int)
    ap.add_argument("--robot", default="panda", help="the demonstrations are the Panda's")
    ap.add_argument("--ee-frame")
    ap.add_argument("--controller", default="golden", choices=tuple(CONTROLLERS))
    ap.add_argument("--plant", default="exact", choices=("exact", "mismatch"))
    ap.add_argument("--law", default="joint-bias", choices=("paper", "joint-bias"))
    ap.add_argument("--kp", type=float, default=400.0)
    ap.add_argument("--kv", type=float, default=40.0)
    ap.add_argument("--kn", type=float, default=10.0,
                    help="null-space damping, N m s/rad (default 10: see the module docstring)")
    ap.add_argument("--damping", type=float, default=0.01)
    ap.add_argument("--gate", default="off", choices=("on", "off"))
    ap.add_argument("--threshold", type=float, default=0.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--seed", type=int, default=0, help="perception noise (policy.evaluate)")
    ap.add_argument("--max-steps", type=int, help="frames per scene (default 300)")
    ap.add_argument("--out", help="OUT.json")
    ap.add_argument("--record", help="DIR for per-scene arrays and segments")
    ap.add_argument("--figure", help="PNG of the first policy's first scene on the plant")
    ap.add_argument("--write", action="store_true",
                    help="put the table into docs/RESULTS.md (block policy-loop)")
    args = ap.parse_args(argv)
    try:
        results = run(args)
    except ValueError as exc:
        print(f"sim.policy_loop: error: {exc}", file=sys.stderr)
        return 2
    text = table(results)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {args.out}")
    if args.write:
        from policy.report import update_results
        s = results[0]["settings"]
        cmd = " ".join(sys.argv[1:]) if argv is None else " ".join(argv)
        update_results("policy-loop", f"Command: `python -m sim.policy_loop {cmd}` "
                       f"({s['controller']} controller, {s['plant']} plant, law {s['law']}, kp "
                       f"{s['kp']:g}, kv {s['kv']:g}, kn {s['kn']:g}, damping {s['damping']:g}, "
                       f"{s['rate']:g} Hz, perception-noise seed {s['seed']}).\n\n" + text,
                       section=LOOP_SECTION)
        print("wrote docs/RESULTS.md (policy-loop)")
    return 0


def run(args) -> list:
    import torch
    from golden.robot import load_robot
    from policy.model import load_checkpoint
    from policy.train import load_sets
    torch.set_num_threads(1)
    check_nonnegative(args, ("kp", "kv", "kn", "damping", "threshold", "rate"))
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.per_family < 1:
        raise ValueError(f"--per-family must be >= 1, got {args.per_family}")
    if args.threshold and args.gate != "on":
        raise ValueError("--threshold needs --gate on")
    if args.gate == "on" and args.controller != "fixed":
        raise ValueError("the gate is the accelerator's: --gate on needs --controller fixed")
    robot = load_robot(args.robot, args.ee_frame)
    models = [load_checkpoint(c)[0] for c in checkpoints(args.checkpoint)]
    sets = load_sets(args.data, args.data_seed)
    splits = ("test", "unseen") if args.split == "both" else (args.split,)
    for split in splits:
        if split not in sets:
            raise ValueError(f"{args.data} has no {split} split")
    ep = Episode(robot=args.robot, ee_frame=args.ee_frame, segments=np.zeros((0, WIDTH)),
                 controller=args.controller, plant=args.plant, gate=args.gate == "on",
                 threshold=args.threshold, law=args.law, kp=args.kp, kv=args.kv, kn=args.kn,
                 damping=args.damping, rate=args.rate)
    from sim.closed_loop import _check_words
    _check_words(robot, ep)
    settings = {k: getattr(args, k) for k in ("checkpoint", "robot", "controller", "plant",
                                               "law", "kp", "kv", "kn", "damping", "gate",
                                               "threshold", "rate", "seed", "max_steps")}
    results = []
    for model in models:
        entry = {"name": model.cfg.name, "settings": settings}
        for split in splits:
            ds = sets[split]
            idx = choose_episodes(ds, args.per_family, args.episode)
            res, ex, _ = evaluate_split(model, ds, idx, robot, ep, args.seed, progress=True,
                                        max_steps=args.max_steps)
            print(report(model.cfg.name, split, res), flush=True)
            if args.record:
                for path in record(ex, Path(args.record) / model.cfg.name, split, idx):
                    print(f"wrote {path}; replay: {replay_command(path, args)}")
            entry[split] = res
            if args.figure and not results and split == splits[0]:
                plot_scene(ex, 0, f"{model.cfg.name}, {split} scene {idx[0]} "
                           f"({FAMILIES[ds.ep_family[idx[0]]]}), {args.controller} controller, "
                           f"{args.plant} plant, law {args.law}", args.figure)
                print(f"wrote {args.figure}")
        results.append(entry)
    return results


if __name__ == "__main__":
    sys.exit(main())
