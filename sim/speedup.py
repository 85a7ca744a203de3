"""The paper's speed-up model (Sec. 4.4, 6.3) with the control latencies measured here.

    python -m sim.speedup [--robot panda] [--clock-mhz 100] [--rate 1000] [--steps 10000]
                          [--policy-results runs/policy/sweep/results.json] [--write]
                                                                             (make speedup)

Measured here: the accelerator's step through its bus (sim.host.bus_timing: state frame in to
result frame out, full step, amaranth.sim) at an assumed clock (no place-and-route has
measured one), and the same TS-CTC step on this machine's CPU (golden.cpu_baseline: C++ with
Pinocchio -O3, Python with Pinocchio's bindings, the NumPy golden model). Taken from the
paper (golden.paper): the baseline frame, 249.4 ms = LLM inference 72.7 % + control 9.9 % +
communication 17.4 %, and the frame rate (30 Hz).

Frame pipeline (per inference, which a policy turns into T frames of trajectory):
    baseline       every frame: inference + communication + the paper's control time
    Corki-T        inference + control of T frames (T * rate / 30 steps) + the communication
                   the robot's motion does not hide, max(0, comm - T / 30 s) (the next image
                   is sent while the robot executes); per frame: divided by T
    Corki-SW       Corki-5 with the step on this machine's CPU (C++) instead of the accelerator
    Corki-ADAP     Corki-T with T = the adaptive policy's measured steps per inference
                   (--policy-results: `make policy-sweep`'s results.json; else not shown)
Energy per frame: each stage's time at an assumed power (POWER_W, with its sources); the
communication's energy is paid even where its time is hidden.
--write puts the tables into docs/RESULTS.md (section "System speed-up model").
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from golden import paper

VARIANTS = tuple(range(1, 10))
SW_VARIANT = 5
# Power while each stage runs (W): assumptions, not measurements (the paper's NVML readings are
# not published as numbers). GPU: NVIDIA V100 PCIe board power (datasheet, 250 W); robot CPU:
# Intel Core i7-6770HQ TDP (Intel ARK, 45 W); radio: a Wi-Fi module transmitting (2 W, a
# typical 802.11ac module figure); FPGA: the ZC706 running the accelerator (5 W: no Vivado
# power report exists here, so this is a guess of the order of magnitude).
POWER_W = {"gpu": 250.0, "cpu": 45.0, "radio": 2.0, "fpga": 5.0}
ENERGY_VARIANT = 9


def control_latencies(robot, clock_mhz, steps) -> dict:
    """{name: seconds per control step}: the accelerator through its bus and the CPU ones."""
    from golden.cpu_baseline import measure
    from sim.host import bus_timing
    bus = bus_timing(robot)
    cpu = measure(robot, steps)
    out = {f"accelerator, {bus['total']} cycles at {clock_mhz:g} MHz (assumed clock)":
           bus["total"] / (clock_mhz * 1e6)}
    for name in ("C++ Pinocchio, -O3", "Python + Pinocchio bindings",
                 "golden model (NumPy), one state per call"):
        out[f"CPU here: {name}"] = cpu[name][0] * 1e-6
    return out


def frame_ms(T, step_s, rate) -> float:
    """Per-frame latency (ms) of a Corki variant executing T frames per inference."""
    steps = T * rate / paper.FRAME_RATE
    exposed = max(0.0, paper.COMM_MS - 1e3 * T / paper.FRAME_RATE)
    return (paper.LLM_MS + 1e3 * steps * step_s + exposed) / T


def frame_energy_j(T, step_s, rate, control_w) -> float:
    """Energy per frame (J) of a Corki variant: inference on the GPU, T frames of control at
    `control_w`, the frames' communication (sent even when hidden), divided by T frames."""
    steps = T * rate / paper.FRAME_RATE
    return (POWER_W["gpu"] * paper.LLM_MS / 1e3 + control_w * steps * step_s
            + POWER_W["radio"] * paper.COMM_MS / 1e3) / T


def baseline_energy_j() -> float:
    return (POWER_W["gpu"] * paper.LLM_MS + POWER_W["cpu"] * paper.CONTROL_MS
            + POWER_W["radio"] * paper.COMM_MS) / 1e3


def energy_lines(acc_s, rate) -> list:
    base = baseline_energy_j()
    e = frame_energy_j(ENERGY_VARIANT, acc_s, rate, POWER_W["fpga"])
    watts = ", ".join(f"{k} {v:g} W" for k, v in POWER_W.items())
    return ["", f"Energy per frame (assumed power while each stage runs: {watts}; sources and "
            "caveats in sim/speedup.py): baseline "
            f"{base:.2f} J, Corki-{ENERGY_VARIANT} {e:.2f} J, "
            f"{base / e:.1f}x lower (paper: {paper.ENERGY_RATIO:g}x lower for Corki-9)."]


def tables(lat: dict, rate: float, adap_T=None) -> str:
    acc_name = next(k for k in lat if k.startswith("accelerator"))
    acc = lat[acc_name]
    rows = ["Control step (one TS-CTC step, full, gate off):", "",
            "| implementation | us / step | accelerator speed-up |", "|---|---|---|"]
    for name, s in lat.items():
        rows.append(f"| {name} | {1e6 * s:.2f} | {s / acc:.2f}x |")
    rows += ["", f"Paper: the accelerator up to {paper.CONTROL_SPEEDUP:g}x faster than the "
             "robot's CPU (i7-6770HQ; its implementation is not published).", "",
             f"Frame pipeline (control at {rate:g} Hz, {rate / paper.FRAME_RATE:.1f} steps per "
             f"frame; inference {paper.LLM_MS:.1f} ms and communication {paper.COMM_MS:.1f} ms "
             "per inference from the paper):", "",
             "| variant | ms / frame | frames / s | speed-up | paper's speed-up |",
             "|---|---|---|---|---|", f"| baseline (paper's frame) | {paper.FRAME_MS:.1f} | "
             f"{1e3 / paper.FRAME_MS:.1f} | 1.00x | 1.0x |"]
    cpp = lat["CPU here: C++ Pinocchio, -O3"]
    runs = [(f"Corki-{T}", T, acc) for T in VARIANTS]
    sw = (f"(paper: Corki-SW +{100 * paper.SW_SLOWDOWN:.1f} % over Corki-5, {paper.SW_HZ:g} "
          f"vs {paper.CORKI5_HZ:g} Hz)")
    runs.insert(SW_VARIANT, ("Corki-SW (Corki-5, C++ step on this CPU)", SW_VARIANT, cpp))
    if adap_T is not None:
        runs.append((f"Corki-ADAP ({adap_T:.2f} steps / inference, measured)", adap_T, acc))
    for name, T, s in runs:
        ms = frame_ms(T, s, rate)
        ref = paper.SPEEDUPS.get(name.split(" ")[0], sw if name.startswith("Corki-SW") else "-")
        rows.append(f"| {name} | {ms:.1f} | {1e3 / ms:.1f} | {paper.FRAME_MS / ms:.2f}x | "
                    f"{ref if isinstance(ref, str) else f'{ref:g}x'} |")
    return "\n".join(rows + energy_lines(acc, rate))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.speedup", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--clock-mhz", type=float, default=100.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--policy-results")
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    from golden.robot import load_robot
    adap = None
    if args.policy_results:
        try:
            doc = json.loads(Path(args.policy_results).read_text())
            found = [r for r in doc["results"] if r["name"] == "Corki-ADAP"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"sim.speedup: error: cannot read {args.policy_results}: {exc}",
                  file=sys.stderr)
            return 2
        if not found:
            print(f"sim.speedup: error: no Corki-ADAP in {args.policy_results}", file=sys.stderr)
            return 2
        adap = float(found[0]["seen"]["steps_per_inference"])
    lat = control_latencies(load_robot(args.robot), args.clock_mhz, args.steps)
    text = tables(lat, args.rate, adap)
    print(text)
    if args.write:
        from golden.report import write_section
        write_section("System speed-up model", "Command: `make speedup` (`python -m "
                      "sim.speedup --write`); the model and its assumptions: sim/speedup.py. "
                      "CPU times are medians on this machine as it was loaded when the "
                      "command ran; the accelerator's clock is an assumption until "
                      "place-and-route measures one."
                      "\n\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
