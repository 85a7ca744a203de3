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
Frame by frame (one episode of EPISODE_FRAMES frames, steady state): a Corki frame that runs
an inference sees the inference, the unhidden communication and its own frame of control; the
other frames of the trajectory see their control only. The baseline's frames are all the
paper's 249.4 ms (its stages are published as means only). Corki-SW's control per frame is the
sum of the C++ step times measured here, in the order measured (33 or 34 steps a frame at
1000 Hz); the accelerator's step is a fixed cycle count. Sorted, the same frames are the
long-tail plot. Corki-ADAP is not drawn: the policy sweep records its mean steps per
inference, not the length of each trajectory.
--write puts the tables into docs/RESULTS.md (section "System speed-up model") and the two
figures into docs/figures/ (frame_latency.png, latency_long_tail.png).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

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
EPISODE_FRAMES = 45              # 1.5 s of policy frames: whole 1-, 5- and 9-frame runs
PLOT_VARIANTS = (1, 5, 9)
FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
FRAME_FIGURE, TAIL_FIGURE = "frame_latency.png", "latency_long_tail.png"
CPP = "CPU here: C++ Pinocchio, -O3"


def control_latencies(robot, clock_mhz, steps) -> tuple:
    """({name: seconds per control step}, the C++ step's per-step seconds in the order timed):
    the accelerator through its bus and the CPU ones. The C++ row is the median of those
    samples (a run of the same executable on the same seeded states as golden.cpu_baseline's
    own, which checks the torques)."""
    from golden.cpu_baseline import measure, run_cpp, states
    from sim.host import bus_timing
    bus = bus_timing(robot)
    cpu = measure(robot, steps)
    _, ns = run_cpp(robot, states(robot, steps, 1))
    samples = np.asarray(ns, float) * 1e-9
    out = {f"accelerator, {bus['total']} cycles at {clock_mhz:g} MHz (assumed clock)":
           bus["total"] / (clock_mhz * 1e6), CPP: float(np.median(samples))}
    for name in ("Python + Pinocchio bindings", "golden model (NumPy), one state per call"):
        out[f"CPU here: {name}"] = cpu[name][0] * 1e-6
    return out, samples


def frame_ms(T, step_s, rate) -> float:
    """Per-frame latency (ms) of a Corki variant executing T frames per inference."""
    steps = T * rate / paper.FRAME_RATE
    exposed = max(0.0, paper.COMM_MS - 1e3 * T / paper.FRAME_RATE)
    return (paper.LLM_MS + 1e3 * steps * step_s + exposed) / T


def inference_frames(T, n_frames) -> np.ndarray:
    """(n_frames,) bool: the frames of an episode that run an inference, Corki-T (every T-th
    frame from frame 0)."""
    return np.arange(n_frames) % T == 0


def control_ms_per_frame(n_frames, rate, step_s=None, samples_s=None) -> np.ndarray:
    """(n_frames,) control time (ms) of each frame: rate / 30 steps of step_s each (a fixed step,
    fractional steps as in frame_ms), or the measured samples_s in order (cycled), frame i
    taking steps round(i * rate / 30) .. round((i + 1) * rate / 30) - 1."""
    spf = rate / paper.FRAME_RATE
    if samples_s is None:
        return np.full(n_frames, 1e3 * spf * step_s)
    samples_s = np.asarray(samples_s, float)
    edges = np.rint(np.arange(n_frames + 1) * spf).astype(int)
    cum = np.concatenate([[0.0], np.cumsum(samples_s[np.arange(edges[-1]) % len(samples_s)])])
    return 1e3 * (cum[edges[1:]] - cum[edges[:-1]])


def frame_latencies_ms(T, n_frames, rate, step_s=None, samples_s=None) -> tuple:
    """Corki-T frame by frame: ((n_frames,) latency ms each frame sees, (n_frames,) bool
    inference frames). An inference frame pays the inference, the communication T frames of
    motion do not hide and its control; the others their control (steady state: the first
    frame's image is treated as sent during a previous trajectory)."""
    infer = inference_frames(T, n_frames)
    exposed = max(0.0, paper.COMM_MS - 1e3 * T / paper.FRAME_RATE)
    lat = control_ms_per_frame(n_frames, rate, step_s, samples_s) + infer * (
        paper.LLM_MS + exposed)
    return lat, infer


def baseline_latencies_ms(n_frames) -> np.ndarray:
    """The baseline frame by frame: every frame the paper's inference + communication +
    control (the paper publishes their means only, so every frame is the same)."""
    return np.full(n_frames, paper.LLM_MS + paper.COMM_MS + paper.CONTROL_MS)


def relative_variation(lat) -> float:
    """Standard deviation / mean of frame latencies (the paper does not define its measure)."""
    lat = np.asarray(lat, float)
    return float(np.std(lat) / np.mean(lat))


def episode(lat: dict, samples_s, rate, n_frames=EPISODE_FRAMES) -> dict:
    """{name: ((n_frames,) latency ms, (n_frames,) bool inference)} for the plots."""
    acc = next(v for k, v in lat.items() if k.startswith("accelerator"))
    out = {"baseline": (baseline_latencies_ms(n_frames), np.ones(n_frames, bool))}
    for T in PLOT_VARIANTS:
        out[f"Corki-{T}"] = frame_latencies_ms(T, n_frames, rate, step_s=acc)
        if T == SW_VARIANT:
            out["Corki-SW"] = frame_latencies_ms(T, n_frames, rate, samples_s=samples_s)
    return out


STYLE = {"baseline": ("black", "-"), "Corki-1": ("tab:blue", "-"), "Corki-5": ("tab:orange", "-"),
         "Corki-SW": ("tab:red", ":"), "Corki-9": ("tab:green", "-")}


def plot_frames(series: dict, path: Path, rate) -> Path:
    """Frame-by-frame latency of one episode, a panel per variant (shared log scale: the
    troughs are a fraction of a ms, the crests 180 ms and more)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(series), 1, figsize=(9, 1.45 * len(series) + 1.2),
                             sharex=True, sharey=True)
    for ax, (name, (lat, infer)) in zip(axes, series.items()):
        color, _ = STYLE.get(name, (None, "-"))
        x = np.arange(len(lat))
        ax.step(x, lat, where="mid", color=color, lw=1.3)
        ax.plot(x[infer], lat[infer], "o", color=color, ms=3.5)
        ax.set_yscale("log")
        ax.grid(True, which="major", alpha=0.3)
        ax.text(0.995, 0.5, f"{name}\nmean {lat.mean():.1f} ms", transform=ax.transAxes,
                ha="right", va="center", fontsize=8.5,
                bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
    axes[-1].set_xlabel(f"frame of the episode (30 Hz policy frames; control at {rate:g} Hz)")
    fig.supylabel("latency the frame sees (ms, log scale)", fontsize=10)
    fig.suptitle("Frame-by-frame latency, one episode (dots: frames that run an inference)",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


def plot_long_tail(series: dict, path: Path) -> Path:
    """The same frames sorted, longest first, against the share of frames."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for name, (lat, _) in series.items():
        color, ls = STYLE.get(name, (None, "-"))
        srt = np.sort(lat)[::-1]
        share = 100.0 * (np.arange(len(srt)) + 0.5) / len(srt)
        ax.step(share, srt, where="mid", color=color, ls=ls,
                lw=1.3 if ls == "-" else 2.2, alpha=0.8 if ls == "-" else 1.0,
                label=f"{name} (mean {lat.mean():.1f} ms, relative variation "
                f"{relative_variation(lat):.2f})")
    ax.set_yscale("log")
    ax.set_xlabel("frames, sorted by latency, longest first (% of the episode)")
    ax.set_ylabel("frame latency (ms, log scale)")
    ax.set_title("Sorted frame latency (long tail); relative variation = std / mean")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="center right", framealpha=0.9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


def figure_lines(series: dict, rate, samples_s=None) -> list:
    """The figures' references and what they show, for docs/RESULTS.md (samples_s: the C++
    step times the Corki-SW series was built from, for their spread)."""
    n = len(next(iter(series.values()))[0])
    c5, sw = series["Corki-5"][0], series["Corki-SW"][0]
    hi5, lo5 = c5.max(), c5.min()
    crest = np.flatnonzero(series["Corki-5"][1])
    cv = {k: relative_variation(v[0]) for k, v in series.items()}
    corki = [k for k in series if k.startswith("Corki-") and k != "Corki-1"]
    lines = ["", f"![frame-by-frame latency](figures/{FRAME_FIGURE})", "",
             f"Frame by frame ({n} frames, {n / paper.FRAME_RATE:g} s of policy frames, "
             "steady state): the baseline is flat at "
             f"{paper.FRAME_MS:.1f} ms; Corki-5 crests at {hi5:.1f} ms on frames "
             f"{', '.join(map(str, crest[:4]))}, ... (every {SW_VARIANT}th: the paper's "
             "'periodical crest, as every 5-time steps, the inference will happen once') and "
             f"sits at {lo5:.3f} ms (its accelerator control) in between, {c5.mean():.1f} ms "
             f"on average, the table's figure ({1e3 / c5.mean():.1f} frames / s; the paper's "
             f"Corki-5: {paper.CORKI5_HZ:g} Hz). Corki-SW's troughs are the C++ step times "
             f"measured here, {sw[~series['Corki-SW'][1]].min():.3f} to "
             f"{sw[~series['Corki-SW'][1]].max():.3f} ms a frame "
             f"({rate / paper.FRAME_RATE:.1f} steps)"
             + ("" if samples_s is None else
                f"; the episode takes the first {round(n * rate / paper.FRAME_RATE)} in "
                f"the order timed; of all {len(samples_s)} steps timed, median "
                f"{1e6 * np.median(samples_s):.2f} us, 99th percentile "
                f"{1e6 * np.percentile(samples_s, 99):.2f} us, slowest "
                f"{1e6 * np.max(samples_s):.0f} us, the slow ones most likely other processes "
                "preempting ours on this shared, loaded machine, so the long frames move "
                "from run to run")
             + f"; {sw.mean():.2f} ms on average "
             f"({100 * (sw.mean() / c5.mean() - 1):+.1f} % against Corki-5; the paper: "
             f"+{100 * paper.SW_SLOWDOWN:.1f} %; the control is too small a part of a frame "
             "here for the CPU to matter). Corki-ADAP (the paper's 'more flexible crest and "
             "trough') is not drawn: the policy sweep records only its mean steps per "
             "inference, not each trajectory's length.", "",
             f"![sorted frame latency](figures/{TAIL_FIGURE})", "",
             "Sorted, the same frames: the Corki frames split into a few crests (the "
             "inference frames) and a long floor of control-only frames ("
             + "; ".join(f"{k} {100 * v[1].mean():.0f} % of frames at up to {v[0].max():.1f} ms, "
                         f"the rest at up to {v[0][~v[1]].max():.3f} ms"
                         for k, v in series.items() if not v[1].all())
             + "). Worst frame: " + ", ".join(f"{k} {v[0].max():.1f} ms"
                                              for k, v in series.items())
             + (" (no Corki frame is slower than the baseline's)" if all(
                 v[0].max() <= series["baseline"][0].max() for v in series.values()) else "")
             + ". Relative variation "
             "(std / mean): " + ", ".join(f"{k} {v:.2f}" for k, v in cv.items()) + ". The "
             f"paper: the baseline's relative variation {100 * paper.LONG_TAIL_BASELINE_LOWER:.1f}"
             " % lower than Corki's (its measure is not defined); here it is "
             f"{100 * (1 - cv['baseline'] / cv[f'Corki-{SW_VARIANT}']):.0f} % lower than "
             f"Corki-{SW_VARIANT}'s, the baseline's being {cv['baseline']:.2f}, because the "
             "baseline's three stages are the paper's means and no "
             "per-frame distribution of its inference, communication or CPU control is "
             "published or measured here. The variation we show comes from which frames run "
             "an inference and, for Corki-SW, from the measured C++ step times; "
             f"{', '.join(corki)} share the crest and differ in how many frames sit on the "
             "floor."]
    return lines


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
    cpp = lat[CPP]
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
    lat, samples = control_latencies(load_robot(args.robot), args.clock_mhz, args.steps)
    text = tables(lat, args.rate, adap)
    series = episode(lat, samples, args.rate)
    text += "\n" + "\n".join(figure_lines(series, args.rate, samples))
    print(text)
    if args.write:
        for path in (plot_frames(series, FIGURES / FRAME_FIGURE, args.rate),
                     plot_long_tail(series, FIGURES / TAIL_FIGURE)):
            print(f"wrote {path}")
        from golden.report import write_section
        command = ("`make speedup` (`python -m sim.speedup --write`)" if adap is None else
                   f"`make speedup POLICY_RESULTS={args.policy_results}` (`python -m "
                   f"sim.speedup --write --policy-results {args.policy_results}`; the results "
                   "of `make policy-sweep`, which can also train Corki-ADAP alone: "
                   "`python -m policy.sweep --variants corki_adap --no-write --threads 1`)")
        write_section("System speed-up model", f"Command: {command}; the model and its "
                      "assumptions: sim/speedup.py. "
                      "CPU times are medians on this machine as it was loaded when the "
                      "command ran; the accelerator's clock is an assumption until "
                      "place-and-route measures one."
                      "\n\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
