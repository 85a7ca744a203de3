"""The policy sweep, one command: `make policy-sweep` (= `python -m policy.sweep`).

Generates the default demonstrations (seeded), trains the per-frame baseline (Corki-1's
encoder, LSTM, per-channel heads and gripper head, one action out), its head ablation
(baseline-shared: one shared head, the earlier baseline), Corki-1/3/5/7/9, Corki-ADAP and
Corki-5 with the close-loop feature (default training configuration each), evaluates all of
them in closed loop on the seen and unseen splits and teacher-forced on the test split
(policy.evaluate), scores a perfect replay of the expert on the same metrics (their floors),
and writes

    runs/policy/sweep/            demos.npz, one RUN/model.pt per variant, results.json
    docs/figures/policy_trajectories.png   x / y / z of one test episode: ground truth,
                                           baseline, Corki-5 (like the paper's figure)
    docs/figures/policy_loss.png           validation loss curves
    docs/RESULTS.md               the table, inside the policy section only

Existing checkpoints whose config matches are reused unless --retrain. Every number is on
synthetic tasks, not CALVIN.

`--obs-delay D` runs the same sweep under the separate, named "late observations" condition
(every observation reaches the policy D frames after it was taken, in training and evaluation;
policy.evaluate): checkpoints under runs/policy/sweep_late{D}, its own RESULTS block
(policy-sweep-late{D}) and figures; the standard condition's block is left alone.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from policy import data as demos
from policy.evaluate import (MAX_STEPS, evaluate_model, expert_replay, open_loop_step_error,
                             open_loop_table, table, trajectory_errors)
from policy.model import PolicyConfig, load_checkpoint, parameter_count
from golden.paper import LLM_MS
from policy.report import RESULTS, update_results
from policy.sim import FAMILIES, PICK_PLACE
from policy.train import DEFAULT_STEPS

VARIANTS = {
    "baseline": PolicyConfig(variant="baseline", take=1),
    "baseline_shared": PolicyConfig(variant="baseline", head="shared", take=1),
    "corki1": PolicyConfig(take=1),
    "corki3": PolicyConfig(take=3),
    "corki5": PolicyConfig(take=5),
    "corki7": PolicyConfig(take=7),
    "corki9": PolicyConfig(take=9),
    "corki_adap": PolicyConfig(adaptive=True),
    "corki5_cl": PolicyConfig(take=5, close_loop=True),
}
FIGURES = RESULTS.parent / "figures"
TRAIN_ORDER = ["baseline", "corki1", "baseline_shared", "corki5", "corki_adap", "corki3", "corki9",
               "corki7", "corki5_cl"]


def train_command(name, cfg: PolicyConfig, out: Path, data_path: Path, steps, seed, threads):
    cmd = [sys.executable, "-m", "policy.train", "--variant", cfg.variant, "--out", str(out / name),
           "--data", str(data_path), "--steps", str(steps), "--seed", str(seed),
           "--threads", str(threads), "--quiet"]
    if cfg.variant == "corki":
        cmd += ["--take", str(cfg.take)]
    if cfg.head != "per_channel":
        cmd += ["--head", cfg.head]
    if cfg.obs_delay:
        cmd += ["--obs-delay", str(cfg.obs_delay)]
    if cfg.adaptive:
        cmd.append("--adaptive")
    if cfg.close_loop:
        cmd.append("--close-loop")
    return cmd


def usable(path: Path, cfg, steps, seed):
    if not path.exists():
        return False
    try:
        model, ckpt = load_checkpoint(path)
    except ValueError as exc:
        print(f"{path}: retraining ({exc})")
        return False
    args = ckpt.get("args", {})
    return model.cfg == cfg and args.get("steps") == steps and args.get("seed") == seed


def train_all(names, out: Path, data_path: Path, steps, seed, jobs, threads, retrain,
              variants=None):
    """Train the variants as `python -m policy.train` processes, `jobs` at a time."""
    variants = VARIANTS if variants is None else variants
    todo = [n for n in names if retrain or not usable(out / n / "model.pt", variants[n], steps, seed)]
    # the comparisons that matter most first, so a sweep cut short leaves them trained
    todo.sort(key=lambda n: TRAIN_ORDER.index(n) if n in TRAIN_ORDER else len(TRAIN_ORDER))
    for n in set(names) - set(todo):
        print(f"{n}: reusing {out / n / 'model.pt'}")
    running = []
    while todo or running:
        while todo and len(running) < jobs:
            n = todo.pop(0)
            (out / n).mkdir(parents=True, exist_ok=True)
            log = open(out / n / "train.log", "w")
            running.append((n, subprocess.Popen(train_command(n, variants[n], out, data_path, steps,
                                                              seed, threads),
                                                stdout=log, stderr=subprocess.STDOUT), log))
            print(f"{n}: training ({threads} thread(s))", flush=True)
        time.sleep(2)
        for item in list(running):
            n, proc, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                if proc.returncode != 0:
                    raise SystemExit(f"{n}: training failed, see {out / n / 'train.log'}")
                print((out / n / "train.log").read_text().strip().splitlines()[-1], flush=True)
    models, histories = {}, {}
    for n in names:
        models[n], ckpt = load_checkpoint(out / n / "model.pt")
        histories[n] = ckpt["history"]
    return models, histories


def figure_trajectories(sets, results_by_name, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ds = sets["test"]
    e = int(np.flatnonzero(ds.ep_family == PICK_PLACE)[0])
    gt = ds.trajectory(e)
    n = len(gt) + 20
    t = np.arange(n) / 30.0
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(t[:len(gt)], gt[:, k], "k-", lw=2.5, label="ground truth (expert)")
        for name, style in (("baseline", "C0--"), ("baseline-shared", "C2:"), ("Corki-5", "C3-")):
            if name not in results_by_name:
                continue
            pos = results_by_name[name]["seen"]["positions"][e, :n]
            ax.plot(t[:len(pos)], pos[:, k], style, lw=1.5, label=name)
        ax.set_ylabel(f"{'xyz'[k]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Closed-loop tool position, test pick_place episode {e} "
                 "(synthetic tasks, not CALVIN)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return e


def figure_loss(histories, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, h in histories.items():
        ax.plot(h["step"], h["val"], label=name)
    ax.set_yscale("log")
    ax.set_xlabel("training step")
    ax.set_ylabel("validation loss")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax.set_title("Validation loss (synthetic tasks, not CALVIN)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None,
                    help="default runs/policy/sweep (runs/policy/sweep_late{D} with --obs-delay D)")
    ap.add_argument("--obs-delay", type=int, default=0,
                    help="the late-observation condition: frames an observation takes to arrive")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    ap.add_argument("--sequences", type=int, default=50)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--retrain", action="store_true")
    ap.add_argument("--jobs", type=int, default=2, help="trainings at once")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads per training / for evaluation (on a shared 2-core "
                         "machine 2 jobs x 1 thread beat 1 job x 2 threads by far)")
    ap.add_argument("--no-write", action="store_true", help="do not touch docs/")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    t_all = time.perf_counter()
    delay = args.obs_delay
    suffix = f" late{delay}" if delay else ""
    tag = f"-late{delay}" if delay else ""
    variants = {n: dataclasses.replace(c, obs_delay=delay) for n, c in VARIANTS.items()}
    out = Path(args.out or ("runs/policy/sweep" + tag.replace("-", "_")))
    out.mkdir(parents=True, exist_ok=True)
    data_path = out / "demos.npz"
    t = time.perf_counter()
    if data_path.exists() and int(np.load(data_path)["seed"]) == args.data_seed:
        sets = demos.load(data_path)
    else:
        sets = demos.generate(args.data_seed, verbose=True)
        demos.save(data_path, sets, args.data_seed)
    t_data = time.perf_counter() - t
    print(f"data seed {args.data_seed}: " + ", ".join(
        f"{s} {d.n_episodes} demos / {len(d.episode)} frames" for s, d in sets.items()))

    names = [n for n in args.variants.split(",") if n]
    config = {"variants": names, "data_seed": args.data_seed, "seed": args.seed,
              "steps": args.steps, "sequences": args.sequences, "max_steps": MAX_STEPS,
              "episodes": {s: d.n_episodes for s, d in sets.items()}, "jobs": args.jobs,
              "threads": args.threads}
    print("sweep config:", json.dumps(config), flush=True)
    models, histories = train_all(names, out, data_path, args.steps, args.seed, args.jobs,
                                  args.threads, args.retrain, variants)
    results, open_rows = [], []
    for name in names:
        model = models[name]
        for fb in ((True, False) if model.cfg.close_loop else (True,)):
            res = evaluate_model(model, sets, args.sequences, args.seed, fb, keep_positions=True)
            res["train_seconds"] = histories[name]["seconds"]
            results.append(res)
            print(f"evaluated {res['name']}", flush=True)
        open_rows.append((model.cfg.name, open_loop_step_error(model, sets["test"])))
    floors = {}
    for split, key in (("test", "seen"), ("unseen", "unseen")):
        pos, succ, end = expert_replay(sets[split])
        err = trajectory_errors(pos, sets[split], succ, end)
        floors[key] = {k: float(np.mean(v)) for k, v in err.items()}
    by_name = {r["name"].replace(suffix, ""): r for r in results}   # condition-free names
    tab = table(results)
    otab = open_loop_table(open_rows)
    print(tab)
    print(otab)
    print("perfect expert replay:", json.dumps(floors))
    (out / "results.json").write_text(json.dumps(
        {"config": config, "floors": floors, "open_loop": dict(open_rows),
         "results": [{k: ({kk: vv for kk, vv in v.items() if kk != "positions"}
                          if isinstance(v, dict) else v) for k, v in r.items()} for r in results]},
        indent=1))
    if args.no_write:
        return
    FIGURES.mkdir(parents=True, exist_ok=True)
    command = ("`make policy-sweep` (`python -m policy.sweep`)" if argv is None and len(sys.argv) == 1
               else f"`python -m policy.sweep {' '.join(sys.argv[1:] if argv is None else argv)}`")
    condition = (f"**Late-observation condition: every observation reaches the policy {delay} "
                 f"frames ({delay / 30 * 1e3:.0f} ms) after it was taken, in training and "
                 "evaluation.** " if delay else "")
    lines = [f"{condition}Command: {command}, data seed {args.data_seed}, "
             f"training seed {args.seed}, evaluation seed {args.seed}; "
             f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
             f"{time.perf_counter() - t_all:.0f} s wall in all on 2 CPU cores shared with other "
             f"jobs (data generation {t_data:.0f} s). **Synthetic tasks, not CALVIN.**", ""]
    lines.append("Demonstrations: " + ", ".join(
        f"{s} {d.n_episodes} ({len(d.episode)} frames)" for s, d in sets.items()) +
        f"; {len(FAMILIES)} task families ({', '.join(FAMILIES)}); unseen = held-out "
        "task-parameter combinations. Training: " + ", ".join(
            f"{n} {h['seconds']:.0f} s" for n, h in histories.items()) +
        f" ({args.steps} steps, batch 64, {args.jobs} trainings at once, {args.threads} "
        "thread each, wall clock on a shared machine). Parameters: " + ", ".join(
            f"{models[n].cfg.name} {parameter_count(models[n])}" for n in names) + ".")
    lines += ["", f"Single tasks: one episode per test / unseen demonstration, at most {MAX_STEPS} "
              f"steps; avg len: {args.sequences} sequences of 5 tasks per split. Trajectory "
              "metrics, executed vs expert tool positions, mean over episodes: *time-aligned, "
              "frozen at success* (the earlier metric; the rollout holds its position after its "
              "success while the demonstration goes on), *run on to demo length* (time-aligned, "
              "the policy keeps acting after its success until the demonstration's length) and "
              "*path distance* (timing-free, mean distance between the executed and the expert "
              "polylines, both ways).", "", tab, ""]
    lines.append("A perfect replay of the expert (its own actions executed in the world) scores: " +
                 "; ".join(f"{k}: frozen at success {f['rmse']:.1f} mm, run on {f['rmse_full']:.1f} "
                           f"mm, path {f['path']:.1f} mm" for k, f in floors.items()) +
                 " (the frozen metric's floor; the other two are 0 by construction).")
    lines += ["", "Teacher-forced first step on the noise-free test demonstrations (every frame "
              "t >= 11, the variant's real / skipped pattern): RMS 3-D position error per family, "
              "RMS error per action channel (all families), gripper state mismatch. Also "
              f"`python -m policy.evaluate --runs {out} --data {data_path} --open-loop`.", "",
              otab, ""]
    lines += target_lines(by_name, models, names)
    lines += ["", system_table(results)]
    if "baseline" in by_name and "Corki-5" in by_name:
        e = figure_trajectories(sets, by_name, FIGURES / f"policy_trajectories{tag}.png")
        lines += ["", f"![x/y/z of test pick_place episode {e}: ground truth, baselines, Corki-5]"
                  f"(figures/policy_trajectories{tag}.png)"]
    figure_loss(histories, FIGURES / f"policy_loss{tag}.png")
    lines += ["", f"![validation loss curves](figures/policy_loss{tag}.png)"]
    update_results("policy-sweep" + tag, "\n".join(lines))
    print(f"wrote {RESULTS} (policy section) and {FIGURES}/policy_*.png")




def system_table(results) -> str:
    """What the inferences cost with the paper's per-inference model time."""
    rows = [f"Model time that follows from the inference counts, with the paper's RoboFlamingo "
            f"LLM time of {LLM_MS:.1f} ms per inference (72.7 % of 249.4 ms per frame, SPEC "
            "section 7; communication, 17.4 %, is also paid per inference). Seen split:", "",
            "| policy | inferences / episode | LLM s / episode | LLM ms / executed step |",
            "|---|---|---|---|"]
    for r in results:
        m = r["seen"]
        rows.append(f"| {r['name']} | {m['inferences']:.1f} | {m['inferences'] * LLM_MS / 1e3:.1f} | "
                    f"{LLM_MS / m['steps_per_inference']:.1f} |")
    return "\n".join(rows)


def target_lines(by_name, models, names) -> list:
    lines = []
    b_key = {n: models[n].cfg.name.split(" late")[0] for n in names}
    inv = {v: k for k, v in b_key.items()}
    if "baseline" in inv and "Corki-1" in inv:
        pb, pc = parameter_count(models[inv["baseline"]]), parameter_count(models[inv["Corki-1"]])
        lines.append(f"- Fairness check: baseline {pb} vs Corki-1 {pc} parameters, "
                     f"{abs(pb - pc) / pc * 100:.1f} % apart (<= 10 %: "
                     f"{'yes' if abs(pb - pc) <= 0.1 * pc else 'NO'}).")
    if "baseline" in by_name and "Corki-5" in by_name:
        for split in ("seen", "unseen"):
            b, c = by_name["baseline"][split], by_name["Corki-5"][split]
            for key, what in (("rmse_mm", "time-aligned frozen"), ("rmse_full_mm", "run-on"),
                              ("path_mm", "path distance")):
                ratio = c[key] / b[key]
                lines.append(f"- Target Corki-5 RMSE <= 0.75 x baseline ({what}), {split}: "
                             f"{c[key]:.1f} / {b[key]:.1f} mm = {ratio:.2f} x -> "
                             f"{'met' if ratio <= 0.75 else 'MISSED'}.")
    if "baseline" in by_name and "Corki-ADAP" in by_name:
        for split in ("seen", "unseen"):
            b, a = by_name["baseline"][split], by_name["Corki-ADAP"][split]
            red = b["inferences"] / a["inferences"]
            ok = red >= 3 and a["success"] >= b["success"]
            lines.append(f"- Target Corki-ADAP >= 3x fewer inferences with success >= baseline, "
                         f"{split}: {b['inferences']:.1f} / {a['inferences']:.1f} = {red:.1f}x fewer, "
                         f"success {a['success']:.2f} vs {b['success']:.2f} -> "
                         f"{'met' if ok else 'MISSED'}.")
    if "baseline" in by_name and "baseline-shared" in by_name:
        for split in ("seen", "unseen"):
            b, h = by_name["baseline"][split], by_name["baseline-shared"][split]
            lines.append(f"- Head ablation, {split}: baseline (per-channel heads) success "
                         f"{b['success']:.2f}, RMSE frozen {b['rmse_mm']:.1f} mm; baseline-shared "
                         f"(one head) {h['success']:.2f}, {h['rmse_mm']:.1f} mm.")
    return lines


if __name__ == "__main__":
    main()
