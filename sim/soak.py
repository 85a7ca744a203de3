"""Soak and fault injection of the whole accelerator through its bus ports (sim/tb_soak.py on
the Verilog top corki_axi): thousands of control steps with random stalls on every AXI channel
and both streams, random register writes and reset pulses between steps, and with --faults
corrupted frames, hangs (the watchdog) and resets timed into every phase of a step; every
result frame bit-exact against the model, counters checked.

    python -m sim.soak --steps 10000 --seed 1 [--sim verilator|icarus] [--faults]

Prints the seed, a tqdm progress bar (result frames checked), then one summary line: steps,
lost, duplicated, reordered, mismatches, counter errors, resets, faults injected by kind and
how each was detected. Exit status 0 when nothing was lost, duplicated, reordered or wrong.

    summary = run_soak(steps, seed, sim="verilator", faults=True)    # the summary dict
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

from hw.build import BUILD

TOP = "corki_axi"


def phase_bounds(robot, key=None) -> tuple[int, int]:
    """(cycles after a step's acceptance at which the pose unit hands over its last link, at
    which the dataflow result h is valid), measured on the dataflow part in amaranth.sim
    (sim.timeline): the soak's boundaries between the dataflow, task-space-chain and tail
    phases. key: cache the measurement under build/soak (the Verilog's cache key: the same
    sources give the same schedule)."""
    cache = BUILD / "soak" / f"phases-{robot.name}-{key}.json" if key else None
    if cache is not None and cache.exists():
        return tuple(json.loads(cache.read_text()))
    from sim.timeline import timeline
    t = timeline(robot)
    out = (max(t["pose"].values()), int(t["result"]))
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(out))
    return out


def run_soak(steps, seed, sim="verilator", faults=False, robot_spec="panda", progress=True,
             fault_rate=None):
    """Build (cached) and run the soak -> its summary dict (sim/tb_soak.py writes it), plus
    "fails" (cocotb failures) and "wall_s"."""
    from golden.robot import load_robot
    from hw.build import verilog
    from sim.runner import run_cocotb
    robot = load_robot(robot_spec)
    path = verilog(robot_spec, None, TOP)
    poses, h = phase_bounds(robot, path.parent.name)
    (BUILD / "soak").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="soak-", dir=BUILD / "soak"))
    out, prog = work / "summary.json", work / "progress"
    env = {"CORKI_SEED": str(seed), "CORKI_SOAK_STEPS": str(steps),
           "CORKI_SOAK_FAULTS": str(int(bool(faults))), "CORKI_SOAK_PHASES": f"{poses},{h}",
           "CORKI_SOAK_OUT": str(out), "CORKI_SOAK_PROGRESS": str(prog)}
    if fault_rate is not None:
        env["CORKI_SOAK_FAULT_RATE"] = str(fault_rate)
    done = threading.Event()
    result = {}

    def target():
        try:
            result["tests"], result["fails"], result["results"] = run_cocotb(
                sim, path, TOP, "sim.tb_soak", env)
        finally:
            done.set()
    t0 = time.time()
    th = threading.Thread(target=target, daemon=True)
    th.start()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=steps, unit="step", desc=f"soak seed {seed}", file=sys.stderr)
    while not done.wait(2.0):
        if bar is not None and prog.exists():
            try:
                bar.n = min(steps, int(prog.read_text().split()[0]))
                bar.refresh()
            except (ValueError, IndexError):
                pass
    if bar is not None:
        if prog.exists():
            try:
                bar.n = min(steps, int(prog.read_text().split()[0]))
            except (ValueError, IndexError):
                pass
        bar.close()
    th.join()
    summary = json.loads(out.read_text()) if out.exists() else {"steps": 0}
    summary.update(fails=result.get("fails"), results=str(result.get("results")),
                   total_wall_s=round(time.time() - t0, 1), sim=sim, work=str(work))
    return summary


def summary_line(s) -> str:
    inj = ", ".join(f"{k} {v}" for k, v in sorted(s.get("injected", {}).items())) or "none"
    det = "; ".join(f"{k} {v}" for k, v in sorted(s.get("detected", {}).items())) or "none"
    return (f"soak seed={s.get('seed')} sim={s.get('sim')} steps={s.get('steps', 0)} "
            f"frames_sent={s.get('frames_sent', 0)} lost={s.get('lost', 0)} "
            f"duplicated={s.get('duplicated', 0)} reordered={s.get('reordered', 0)} "
            f"mismatches={s.get('mismatches', 0)} counter_errors={s.get('counter_errors', 0)} "
            f"soft_resets={s.get('soft_resets', 0)} aresets={s.get('aresets', 0)} "
            f"config_writes={s.get('config_writes', 0)} "
            f"trajectory_steps={s.get('trajectory_steps', 0)} (expired "
            f"{s.get('expired_steps', 0)}, early {s.get('early_steps', 0)}) "
            f"cycles={s.get('cycles', 0)} "
            f"wall={s.get('total_wall_s')}s | injected: {inj} | detected: {det}")


def fault_table(s) -> str:
    """A Markdown table of a summary's faults: kind, injected, how each showed (measured)."""
    rows = ["| fault injected | count | what the host saw (count) |", "|---|---|---|"]
    det = s.get("detected", {})
    for kind, count in sorted(s.get("injected", {}).items()):
        key = kind + ":"
        seen = {k[len(key):]: v for k, v in det.items() if k.startswith(key)}
        how = "; ".join(f"{k} ({v})" for k, v in sorted(seen.items()))
        rows.append(f"| {kind.replace('_', ' ')} | {count} | {how} |")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.soak", description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=10000, help="result frames to check")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sim", default="verilator", choices=("verilator", "icarus"))
    ap.add_argument("--faults", action="store_true", help="inject faults (see sim/tb_soak.py)")
    ap.add_argument("--fault-rate", type=float, default=None,
                    help="probability that a batch carries a corrupted frame (default 0.35)")
    ap.add_argument("--json", help="also write the summary here")
    ap.add_argument("--table", action="store_true", help="print the faults as a Markdown table")
    args = ap.parse_args(argv)
    from sim.runner import available_simulators
    if args.sim not in available_simulators():
        print(f"error: simulator {args.sim} not available", file=sys.stderr)
        return 2
    if args.steps < 1:
        print("error: --steps must be >= 1", file=sys.stderr)
        return 2
    print(f"soak: seed={args.seed} steps={args.steps} sim={args.sim} faults={args.faults}",
          flush=True)
    s = run_soak(args.steps, args.seed, args.sim, args.faults, fault_rate=args.fault_rate)
    print(summary_line(s), flush=True)
    for e in s.get("errors", [])[:20]:
        print(f"  error: {e}")
    if args.json:
        Path(args.json).write_text(json.dumps(s, indent=1, sort_keys=True))
    if args.table:
        print(fault_table(s))
    bad = any(s.get(k, 0) for k in ("lost", "duplicated", "reordered", "mismatches",
                                    "counter_errors"))
    return 1 if bad or s.get("fails") or s.get("steps", 0) < args.steps else 0


if __name__ == "__main__":
    sys.exit(main())
