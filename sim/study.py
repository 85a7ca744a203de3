"""The approximation study (paper Sec. 6.4, Fig. "sense") in closed loop.

    python -m sim.study [--robot panda] [--jobs 2] [--quick] [--doc docs/APPROXIMATION.md]
                                                                               (make study)
    python -m sim.study --scene REC.npz [--jobs 2] [--doc docs/APPROXIMATION_POLICY.md]
                                                                        (make study-policy)

The gate's threshold is swept over its range on hand-written trajectories (sim.trajectories
circles), each run by the accelerator's bit-accurate model in closed loop on the MuJoCo plant
(sim.closed_loop, controller `fixed`, which the RTL matches bit for bit:
tests/test_closed_loop.py). For each run: the fraction of updates skipped per matrix group
and overall (the mean over the three groups: the paper's "matrix updates skipped"), tracking
RMSE and max error against the gate-off run, and the cycles per step, from a table of the
RTL's latency for every combination of recomputed groups (sim.step.cycles_by_update:
ControlStep in amaranth.sim), so the speed-up is the RTL's. Laws: `joint-bias` (the target:
no tracking loss at the chosen threshold), `paper` with null-space damping Kn = 10 and without
it. The mismatch plant (armature and damping the controller does not know) at the chosen
threshold. Which joints decide: each group's score is sum_i F_i |q_i - q_ref,i|, so joint i's
share over a run is F_i times its path length, normalised.

With --scene, the trajectory is instead a trained policy's: the segments a scene of
`python -m sim.policy_loop --record DIR` produced, replayed from that scene's q0 (the policy
does not react to the gate here: every threshold runs the same trajectory), joint-bias law,
exact plant; the figure is then docs/figures/approximation_study_policy.png.

Writes the figure docs/figures/approximation_study.png and the tables (--doc), and prints them.
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from hw.build import BUILD, ROOT

THRESHOLDS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.05, 0.4)
PAPER_THRESHOLD = 0.4            # the paper's threshold (40 %)
MISMATCH_THRESHOLDS = (0.002, PAPER_THRESHOLD)
KN = 10.0
TRAJECTORIES = {"circle 5 cm in 2.4 s": dict(radius=0.05, period=2.4),
                "circle 5 cm in 1.2 s (fast)": dict(radius=0.05, period=1.2)}
LAWS = (("joint-bias", 0.0), ("paper", KN), ("paper", 0.0))
FIGURE = ROOT / "docs" / "figures" / "approximation_study.png"
POLICY_FIGURE = ROOT / "docs" / "figures" / "approximation_study_policy.png"
TARGET_SKIP, TARGET_LOSS = 0.51, 0.01


@dataclass(frozen=True)
class Run:
    """One closed-loop run of the study."""
    trajectory: str              # a TRAJECTORIES name, or "policy: REC.npz" (--scene)
    law: str
    kn: float
    threshold: float = None      # None: gate off
    plant: str = "exact"

    @property
    def label(self):
        law = self.law + (f", Kn {self.kn:g}" if self.kn else "")
        return f"{self.trajectory} / {law} / {self.plant}"


def plan(quick=False) -> list:
    """Every Run of the study (quick: the first trajectory, joint-bias, three thresholds)."""
    runs = []
    names = list(TRAJECTORIES)[:1] if quick else list(TRAJECTORIES)
    thresholds = (0.002, 0.01, PAPER_THRESHOLD) if quick else THRESHOLDS
    for k, name in enumerate(names):
        for law, kn in (LAWS[:1] if quick or k else LAWS):
            runs += [Run(name, law, kn)] + [Run(name, law, kn, t) for t in thresholds]
    first = names[0]
    runs += [Run(first, "joint-bias", 0.0, t, "mismatch") for t in (None, *MISMATCH_THRESHOLDS)]
    return runs


POLICY = "policy: "


def policy_plan(scene) -> list:
    """--scene's runs: joint-bias law, exact plant, gate off and every threshold."""
    name = POLICY + str(scene)
    return [Run(name, "joint-bias", 0.0)] + [Run(name, "joint-bias", 0.0, t) for t in THRESHOLDS]


def trajectory(robot, name):
    """(flat segments, q0 or None) of a run's trajectory."""
    if name.startswith(POLICY):
        try:
            rec = np.load(name[len(POLICY):])
        except ValueError:                  # not a .npz (np.load's message is about pickles)
            raise ValueError(f"{name[len(POLICY):]} is not a .npz file") from None
        if not hasattr(rec, "files") or "segments" not in rec or "q0" not in rec:
            raise ValueError(f"{name[len(POLICY):]} is not a sim.policy_loop --record scene "
                             "(no segments / q0)")
        return rec["segments"], rec["q0"]
    from sim.trajectories import circle
    return np.array([s.to_array() for s in circle(robot, **TRAJECTORIES[name])]), None


def execute(robot_name, run: Run) -> dict:
    """One run -> metrics plus the per-step updated bits and the per-joint path lengths."""
    from golden.robot import load_robot
    from sim.closed_loop import Episode, metrics, run as run_episode
    robot = load_robot(robot_name)
    segments, q0 = trajectory(robot, run.trajectory)
    ep = Episode(robot=robot_name, segments=segments, q0=q0,
                 controller="fixed", plant=run.plant, gate=run.threshold is not None,
                 threshold=run.threshold or 0.0, law=run.law, kn=run.kn)
    res = run_episode(ep)
    m = metrics(res)
    bits = (res["updated"] * (1 << np.arange(res["updated"].shape[1]))).sum(1)
    m["bits"] = np.bincount(bits, minlength=8).tolist()
    m["path"] = np.abs(np.diff(res["q"], axis=0)).sum(0).tolist()
    m["max_dq"] = float(np.abs(res["dq"]).max())
    return m


def cycle_table(robot, law) -> dict:
    """sim.step.cycles_by_update, cached in build/study (keyed by the RTL's design hash)."""
    from hw.build import verilog
    from sim.step import cycles_by_update
    key = verilog(robot.name, None, "step").parent.name
    path = BUILD / "study" / f"cycles-{robot.name}-{law}-{key}.json"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cycles_by_update(robot, law)))
    return {int(k): v for k, v in json.loads(path.read_text()).items()}


def summarise(robot, runs, results) -> list:
    """Rows: run, skipped per group and overall, RMSE (mm) and its change vs gate off, max
    error, mean cycles per step and speed-up (RTL cycle table)."""
    tables = {law: cycle_table(robot, law) for law in {r.law for r in runs}}
    base = {(r.trajectory, r.law, r.kn, r.plant): results[r] for r in runs if r.threshold is None}
    rows = []
    for r in runs:
        m, b = results[r], base[(r.trajectory, r.law, r.kn, r.plant)]
        cyc = sum(c * tables[r.law][k] for k, c in enumerate(m["bits"]) if c) / sum(m["bits"])
        full = tables[r.law][7]
        rows.append(dict(run=r, skipped=m["skipped"], skip_all=float(np.mean(
            list(m["skipped"].values()))), rmse=m["pos_rmse_mm"], max=m["pos_max_mm"],
            loss=m["pos_rmse_mm"] / b["pos_rmse_mm"] - 1, cycles=cyc, speedup=full / cyc,
            max_dq=m["max_dq"], flags=m["flags"]))
    return rows


def deciding_joints(robot, result) -> dict:
    """{group: per-joint share of the gate's score over a run} (module docstring)."""
    from golden.fixed.taskspace.gate import GROUP_NAMES, factor_words
    words, fracs = factor_words(robot)
    path = np.asarray(result["path"])
    out = {}
    for g, name in enumerate(GROUP_NAMES):
        s = np.asarray(words[g]) * 2.0 ** -fracs[g] * path
        out[name] = s / s.sum() if s.sum() else s
    return out


def markdown(robot, rows, results, command, figure_path=FIGURE) -> str:
    from golden.fixed.taskspace.gate import GROUP_NAMES
    head = ("| trajectory / law / plant | threshold | skipped " + " / ".join(GROUP_NAMES)
            + " (%) | all (%) | RMSE (mm) | vs off | max (mm) | max dq (rad/s) | cycles/step "
            "| speed-up |\n|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for w in rows:
        r = w["run"]
        th = "off" if r.threshold is None else f"{r.threshold:g}"
        sk = " / ".join(f"{100 * w['skipped'][g]:.1f}" for g in GROUP_NAMES)
        lines.append(f"| {r.label} | {th} | {sk} | {100 * w['skip_all']:.1f} | "
                     f"{w['rmse']:.4f} | {100 * w['loss']:+.2f} % | {w['max']:.4f} | "
                     f"{w['max_dq']:.3f} | {w['cycles']:.1f} | {w['speedup']:.3f}x |")
    verdict = _verdicts(rows)
    first = [r for r in results if r.threshold == PAPER_THRESHOLD and r.law == "joint-bias"
             and r.plant == "exact"][0]
    shares = deciding_joints(robot, results[first])
    joints = "\n".join(f"- {g}: " + ", ".join(
        f"joint {i + 1} {100 * v:.0f} %" for i, v in sorted(enumerate(s), key=lambda x: -x[1])[:3])
        for g, s in shares.items())
    return (f"# Approximation study ({robot.name}, closed loop)\n\nGenerated by `{command}` "
            "(sim/study.py). Controller: the accelerator's bit-accurate model (the RTL "
            "matches it bit for bit in closed loop); plant: MuJoCo, RK4 at 1 kHz; kp 400, "
            "kv 40, damping 0.01. Cycles per step: the RTL's latency for each combination "
            "of recomputed groups (ControlStep in amaranth.sim), averaged over the run.\n\n"
            f"![approximation study](figures/{figure_path.name})\n\n"
            "## Against the target (>= 51 % of matrix updates skipped, tracking RMSE at most "
            "1 % above gate off)\n\n" + "\n".join(verdict)
            + "\n\n## Which joints decide (share of each group's score, "
            f"{first.trajectory}, threshold {PAPER_THRESHOLD:g})\n\n" + joints
            + "\n\n## Every run\n\n" + head + "\n".join(lines) + "\n")


def _meets(w) -> bool:
    return w["skip_all"] >= TARGET_SKIP and w["loss"] <= TARGET_LOSS


def _verdicts(rows) -> list:
    """Per curve (trajectory, law, plant): the paper's threshold, and the largest threshold
    that meets both targets (or that none does)."""
    curves = {}
    for w in rows:
        if w["run"].threshold is not None:
            curves.setdefault(w["run"].label, []).append(w)
    out = []
    for label, ws in curves.items():
        paper = [w for w in ws if w["run"].threshold == PAPER_THRESHOLD]
        ok = [w for w in ws if _meets(w)]
        parts = [f"at {w['run'].threshold:g} (the paper's): {100 * w['skip_all']:.1f} % skipped, "
                 f"RMSE {100 * w['loss']:+.2f} %, {'met' if _meets(w) else 'not met'}"
                 for w in paper]
        if ok:
            best = max(ok, key=lambda w: w["run"].threshold)
            parts.append(f"largest threshold meeting both: {best['run'].threshold:g} "
                         f"({100 * best['skip_all']:.1f} % skipped, RMSE "
                         f"{100 * best['loss']:+.2f} %, speed-up {best['speedup']:.2f}x)")
        else:
            parts.append("no threshold swept meets both")
        out.append(f"- {label}: " + "; ".join(parts))
    return out


def figure(rows, path=FIGURE):
    """Skip rate and tracking loss against the threshold, one curve per trajectory and law."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    groups = {}
    for w in rows:
        r = w["run"]
        if r.threshold is not None and r.plant == "exact":
            groups.setdefault(f"{r.trajectory}, {r.law}" + (f" Kn {r.kn:g}" if r.kn else ""),
                              []).append(w)
    for name, ws in groups.items():
        t = [w["run"].threshold for w in ws]
        ax1.semilogx(t, [100 * w["skip_all"] for w in ws], "o-", label=name)
        ax2.semilogx(t, [100 * w["loss"] for w in ws], "o-", label=name)
    ax1.axhline(100 * TARGET_SKIP, color="gray", ls="--", lw=0.8)
    ax2.axhline(100 * TARGET_LOSS, color="gray", ls="--", lw=0.8)
    ax1.set(xlabel="gate threshold (relative change)", ylabel="matrix updates skipped (%)")
    ax2.set(xlabel="gate threshold (relative change)", ylabel="tracking RMSE vs gate off (%)")
    ax2.set_yscale("symlog", linthresh=1)
    ax1.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--doc", help="write the tables to this markdown file")
    ap.add_argument("--scene", help="a sim.policy_loop --record scene .npz: the study on it")
    args = ap.parse_args(argv)
    from golden.robot import load_robot
    from tqdm import tqdm
    robot = load_robot(args.robot)
    if args.scene:
        try:
            trajectory(robot, POLICY + args.scene)
        except (OSError, ValueError) as exc:
            print(f"sim.study: error: cannot use --scene {args.scene}: {exc}", file=sys.stderr)
            return 2
    runs = policy_plan(args.scene) if args.scene else plan(args.quick)
    with ProcessPoolExecutor(max(args.jobs, 1)) as pool:
        futures = {r: pool.submit(execute, args.robot, r) for r in runs}
        results = {r: f.result() for r, f in tqdm(futures.items(), desc="study runs",
                                                 file=sys.stderr)}
    rows = summarise(robot, runs, results)
    fig = POLICY_FIGURE if args.scene else FIGURE
    figure(rows, fig)
    cmd = "python -m sim.study" + (f" --robot {args.robot}" if args.robot != "panda" else "") \
        + (" --quick" if args.quick else "") + (f" --scene {args.scene}" if args.scene else "")
    text = markdown(robot, rows, results, cmd, fig)
    print(text)
    if args.doc:
        (ROOT / args.doc if not args.doc.startswith("/") else __import__("pathlib").Path(
            args.doc)).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
