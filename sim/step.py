"""Python side of the whole-step testbench: model answers in, RTL answers out.

    res = run_step(robot_spec, words, sim="icarus", seed=1, tests="steps")

`words` are the fixed-point inputs of the control steps (`step_words`): q, dq (B, n) and the
targets p_d (B,3), R_d (B,9), dx_d, ddx_d (B,6), with the configuration kp, kv (6,) GAIN and
damping DAMPING ints. Builds (cached) the Verilog of hw.taskspace.control_step.ControlStep for the
robot, computes the bit-accurate model (golden.fixed.dataflow.top then
golden.fixed.taskspace.control_step), runs sim/tb_step.py under cocotb and returns {"tests",
"fails", "results", "model" (TaskSpaceOut), "dataflow" (run_dataflow's dict), "rtl": {field: (B, k)
ints}, "timing": {latency, hw_cycles, ii} when the timing test ran}.
"""
from __future__ import annotations

import numpy as np

from golden.fixed.taskspace import control_step as ts
from golden.fixed.taskspace import gate as gate_model
from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
from golden.robot import load_robot
from hw.build import verilog
from sim.runner import run_testbench


def step_words(robot, q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping, law="paper", kn=0.0,
               gravity_free=False, rate_limit=None, gate_on=False, threshold=0.0):
    """Float steps -> (fixed words dict, host flags (B,)) as the host would send them; the
    options (golden.fixed.taskspace.control_step.Options) travel as words["opts"]."""
    qf, dqf, host_flags = quantize_states(q, dq)
    B = len(qf)
    pd, Rd, dxd, ddxd, sat = ts.targets_fixed(p_d, R_d, dx_d, ddx_d, B)
    kpf, kvf = ts.gains_fixed(kp, kv, 1)
    from golden.fixed.datapath.formats import FLAG_OVERFLOW
    host_flags = host_flags | np.where(sat, FLAG_OVERFLOW, 0)
    return {"q": qf, "dq": dqf, "tick": np.zeros((B, 1), dtype=np.int64),
            "p_d": pd, "R_d": Rd.reshape(B, 9), "dx_d": dxd,
            "ddx_d": ddxd, "kp": kpf[0], "kv": kvf[0],
            "damping": int(ts.damping_fixed(damping, 1)[0]),
            "opts": ts.options_fixed(law, kn, gravity_free, rate_limit, gate_on, threshold)
            }, host_flags


def with_trajectory(words, segment, ticks):
    """`words` (step_words) with their targets from the trajectory unit: `segment` packed
    (golden.fixed.taskspace.trajectory.pack_segment), one tick per step."""
    ticks = np.asarray(ticks, dtype=np.int64).reshape(-1)
    if len(ticks) != len(words["q"]):
        raise ValueError("one tick per step")
    return {**words, "segment": dict(segment), "tick": ticks.reshape(-1, 1), "targets_from": 1}


def trajectory_targets(words):
    """The targets ControlStep uses for `words`: its own, or (targets_from 1) the fixed
    trajectory model's at each tick -> (words with those targets, expired, early, flags)."""
    from golden.fixed.datapath.formats import FLAG_OVERFLOW
    from golden.fixed.taskspace.trajectory import evaluate_fixed
    B = len(words["q"])
    if not words.get("targets_from"):
        z = np.zeros(B, dtype=bool)
        return words, z, z, np.zeros(B, dtype=np.int64)
    ft = evaluate_fixed(words["segment"], words["tick"].reshape(-1))
    new = {**words, "p_d": ft.p_d, "R_d": ft.R_d, "dx_d": ft.dx_d, "ddx_d": ft.ddx_d}
    return new, ft.expired, ft.early, np.where(ft.saturated, FLAG_OVERFLOW, 0)


def model_step(robot, words, carry=None):
    """Bit-accurate model of ControlStep on `words` -> (dataflow dict, TaskSpaceOut).
    carry (golden.fixed.taskspace.control_step.Carry): the steps continue from that state,
    which is updated in place (a closed loop runs one step per call); None: from reset."""
    words, expired, early, tflags = trajectory_targets(words)
    df = run_dataflow(fixed_constants(robot), words["q"], words["dq"])
    df["flags"] = np.asarray(df["flags"], dtype=np.int64) | tflags
    B = len(words["q"])
    out = ts.run_taskspace_fixed(robot, df, words["p_d"], words["R_d"].reshape(B, 3, 3),
                                 words["dx_d"], words["ddx_d"], words["kp"], words["kv"],
                                 words["damping"], words.get("opts", ts.Options()), carry)
    out.expired, out.early = expired, early
    return df, out


def payload_maps(robot, **options):
    """Bit maps of the steps and result payloads: {"in_names", "in_offsets", "in_widths",
    "out_names", ...}; a name is "<field>.<word index>"."""
    from hw.taskspace.control_step import ControlStep, step_layout
    top = ControlStep(fixed_constants(robot), **options)
    top._MustUse__silence = True            # built for its layouts only, never elaborated
    top.tsu._MustUse__silence = True
    top.dataflow._MustUse__silence = True

    def walk(layout, prefix=""):
        for name, f in layout:
            shape = f.shape
            if isinstance(shape, type(layout)) and prefix == "" and name == "regs":
                for sub, g in shape:
                    yield f"{sub}.0", f.offset + g.offset, g.width
            elif hasattr(shape, "length"):
                w = shape.elem_shape.width
                for k in range(shape.length):
                    yield f"{name}.{k}", f.offset + k * w, w
            else:
                yield f"{name}.0", f.offset, f.width
    ins = list(walk(step_layout(robot.n)))
    outs = list(walk(top.result.payload.shape()))
    maps = {}
    for side, items in (("in", ins), ("out", outs)):
        maps[f"{side}_names"] = np.array([x[0] for x in items])
        maps[f"{side}_offsets"] = np.array([x[1] for x in items], dtype=np.int64)
        maps[f"{side}_widths"] = np.array([x[2] for x in items], dtype=np.int64)
    return maps, top.tsu


def expected_fields(tsu, out) -> dict:
    """The model's result fields as the RTL names them: tau, flags and every register."""
    exp = {"exp_tau": np.asarray(out.tau, np.int64), "exp_flags": out.flags[:, None],
           "exp_updated": np.asarray(out.updated, np.int64)[:, None]}
    B = len(out.tau)
    for k in ("expired", "early"):
        v = getattr(out, k)
        exp[f"exp_{k}"] = (np.zeros(B, np.int64) if v is None else np.asarray(v, np.int64))[:, None]
    for f in tsu.out_fields:
        exp[f"exp_{f}"] = np.asarray(out.regs[f], np.int64)[:, None]
    return exp


def factor_registers(robot, opts) -> list:
    """The gate's impact-factor words, g n + i order: opts.factors or the URDF's."""
    rows = opts.factors if opts.factors is not None else gate_model.factor_words(robot)[0]
    return [int(w) for row in rows for w in row]


def run_step(robot_spec, words, sim="icarus", seed=1, tests="steps", ee_frame=None,
             stall_in=0.3, stall_out=0.3, robot=None, spaced=False, **options):
    """spaced: offer each step only after the previous result (so `cycles` is each step's own
    latency, as in a control loop), else back to back."""
    robot = robot or load_robot(robot_spec, ee_frame)
    opts = words.get("opts", ts.Options())
    if (opts.rate or opts.gate) and set(tests.split(",")) - {"steps"}:
        raise ValueError("with a rate limit or the gate the result depends on the step before: "
                         "run the 'steps' test alone (the others restart mid-sequence)")
    df, out = model_step(robot, words)
    maps, tsu = payload_maps(robot, **options)
    path = verilog(robot_spec, ee_frame, "step", **options)
    B = len(words["q"])
    ins = {f"in_{k}": np.asarray(words[k], np.int64).reshape(B, -1)
           for k in STEP_FIELDS}
    vec = dict(**ins, **maps, **expected_fields(tsu, out),
               kp=np.asarray(words["kp"], np.int64), kv=np.asarray(words["kv"], np.int64),
               damping=np.int64(words["damping"]), law=np.int64(ts.LAWS.index(opts.law)),
               kn=np.int64(opts.kn), gravity_free=np.int64(opts.gravity_free),
               rate_limit=np.int64(opts.rate), gate=np.int64(opts.gate),
               threshold=np.int64(opts.threshold),
               factors=np.asarray(factor_registers(robot, opts), np.int64),
               factor_bits=np.int64(gate_model.FACTOR_BITS))
    if words.get("targets_from"):           # loaded on `segment` after every reset
        from golden.fixed.taskspace.trajectory import SEGMENT_WORDS
        vec["segment"] = np.array([int(words["segment"][w]) for w in SEGMENT_WORDS], np.int64)
    env = {"CORKI_SEED": str(seed), "CORKI_STALL_IN": str(stall_in),
           "CORKI_STALL_OUT": str(stall_out), "CORKI_SPACED": str(int(spaced))}
    res = run_testbench(sim, path, "step", "sim.tb_step", vec, env, tests, "step")
    res.update(model=out, dataflow=df, tsu=tsu)
    return res


def mismatches(res) -> int:
    """Steps whose RTL result differs from the model in any field (all, if none came back)."""
    rtl, out = res.get("rtl"), res["model"]
    B = len(out.tau)
    if rtl is None or len(rtl.get("tau", [])) != B:
        return B
    exp = expected_fields(res["tsu"], out)
    bad = np.zeros(B, dtype=bool)
    for k, v in exp.items():
        bad |= (rtl[k[4:]].reshape(v.shape) != v).reshape(B, -1).any(axis=1)
    return int(bad.sum())


# ---- command line: python -m sim.run tsctc (sim/run.py parses the arguments) ----------------

def _shape_text(shape) -> str:
    return "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"


def load_arrays(path, shapes: dict, what="steps", promote=()) -> dict:
    """IN.npz -> {key: float array} for the command lines (python -m sim.run dataflow,
    tsctc): every key of `shapes` present, real numbers (no complex, string or object
    arrays), its shape (the letter "B" in a shape is the row count, taken from the first
    key; at least one row), finite. `promote`: keys whose 1-D array is one row. SystemExit
    with one clear line on any problem."""
    keys = list(shapes)
    names = ", ".join(keys[:-1]) + " and " + keys[-1] if len(keys) > 1 else keys[0]
    try:
        z = np.load(path)
        raw = {k: np.asarray(z[k]) for k in keys}
    except Exception as exc:          # missing file, not an npz, a key missing: a user error
        raise SystemExit(f"error: {path} must be an .npz with float arrays {names}: {exc}")
    for k, a in raw.items():
        if a.dtype.kind not in "iuf":
            raise SystemExit(f"error: {k} must hold real numbers, got dtype {a.dtype}")
    d = {k: a.astype(float) for k, a in raw.items()}
    for k in promote:
        if d[k].ndim == 1:
            d[k] = d[k][None]
    first = d[keys[0]]
    B = len(first) if first.ndim >= 1 else None
    if B == 0:
        raise SystemExit(f"error: {path} holds no rows ({keys[0]} has shape {first.shape}): "
                         "nothing to run")
    for k, shape in shapes.items():
        want = tuple(B if x == "B" else x for x in shape)
        if d[k].shape != want:
            raise SystemExit(f"error: {k} must have shape {_shape_text(shape)} ({what}), got "
                             f"{d[k].shape}")
        if not np.all(np.isfinite(d[k])):
            raise SystemExit(f"error: {k} has non-finite values")
    return d


def si_outputs(tsu, rtl) -> dict:
    """RTL result fields -> SI arrays J (B,6,n), M (B,n,n), Lambda (B,6,6), hx, F (B,6)."""
    tsp = tsu.program
    B = len(rtl["tau"])
    n = tsp.robot.n
    shapes = {"J": (6, n), "M": (n, n), "Lambda": (6, 6), "hx": (6,), "F": (6,)}
    out = {}
    for name, shape in shapes.items():
        cols = []
        for x in tsp.outputs[name]:
            reg, sign = tsp.resolve(x)
            cols.append(tsp.formats[reg].to_float(rtl[reg].reshape(B)) * sign)
        out[name] = np.stack(cols, -1).reshape(B, *shape)
    return out


def cli_tsctc(args) -> int:
    """Run the whole-step RTL on control steps from an .npz (see sim/run.py's docstring)."""
    import time
    from golden.fixed.datapath.formats import TORQUE
    from sim.runner import available_simulators
    if args.threshold is not None and args.gate != "on":
        raise SystemExit("error: --threshold needs --gate on")
    try:
        robot = load_robot(args.robot, args.ee_frame)
        ts.build_program(robot)               # sizes the words; refuses an arm none can hold
    except ValueError as exc:
        raise SystemExit(f"error: {exc}")
    n = robot.n
    d = load_arrays(args.states, {"q": ("B", n), "dq": ("B", n), "p_d": ("B", 3),
                                  "R_d": ("B", 3, 3), "dx_d": ("B", 6), "ddx_d": ("B", 6),
                                  "kp": (6,), "kv": (6,), "damping": ()},
                    what=f"B steps, n = {n} joints")
    if args.sim not in available_simulators():
        raise SystemExit(f"error: simulator {args.sim} not available "
                         f"(found {available_simulators()})")
    try:
        words, host_flags = step_words(robot, d["q"], d["dq"], d["p_d"], d["R_d"], d["dx_d"],
                                       d["ddx_d"], d["kp"], d["kv"], float(d["damping"]),
                                       law=args.law, kn=args.kn or 0.0,
                                       gravity_free=args.no_gravity, rate_limit=args.rate_limit,
                                       gate_on=args.gate == "on",
                                       threshold=args.threshold or 0.0)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}")
    t0 = time.time()
    res = run_step(args.robot, words, sim=args.sim, seed=args.seed, tests="steps",
                   ee_frame=args.ee_frame, robot=robot, stall_in=0.0, stall_out=0.0,
                   spaced=True)
    if "rtl" not in res:
        raise SystemExit(f"error: the RTL produced no results (see {res['results']})")
    rtl = res["rtl"]
    B = len(d["q"])
    flags = (rtl["flags"].reshape(B) | host_flags).astype(np.int64)
    si = si_outputs(res["tsu"], rtl)
    np.savez(args.out, tau=TORQUE.to_float(rtl["tau"]), flags=flags,
             cycles=rtl["cycles"].reshape(B).astype(np.int64),
             updated=updated_bits(rtl["updated"].reshape(B)), **si)
    bad = mismatches(res)
    skipped = 1.0 - updated_bits(rtl["updated"].reshape(B)).mean(axis=0)
    print(f"{robot.name}: {B} steps on {args.sim} in {time.time() - t0:.1f} s, bit-exact "
          f"mismatches vs fixed model: {bad}, flagged steps: {int(np.count_nonzero(flags))}, "
          f"skipped J/M/Lambda {', '.join(f'{100 * x:.1f} %' for x in skipped)}, "
          f"cycles per step {int(rtl['cycles'].min())}..{int(rtl['cycles'].max())}; "
          f"wrote {args.out}")
    return 1 if bad or res["fails"] else 0


def updated_bits(words) -> np.ndarray:
    """`updated` words (B,) -> (B, groups) bool, columns in golden.fixed.taskspace.gate.GROUP_NAMES."""
    from golden.fixed.taskspace.gate import GROUP_NAMES
    w = np.asarray(words, dtype=np.int64)
    return np.stack([(w >> g) & 1 for g in range(len(GROUP_NAMES))], -1).astype(bool)


# ---- make sim: the whole-step table --------------------------------------------------------

STEP_LATENCY_TARGET = 400            # cycles, Panda full step (issue target; stretch 300)
SUMMARY_STEPS = {"verilator": 200, "icarus": 10}    # Icarus: ~4 s a step (docs/RESULTS.md)


def summary(seed, sims, table, bound_checks, check_cell, verdict) -> int:
    """Print the whole-step table of `make sim` on each simulator; returns 0 if every row
    passes (cocotb, bit-exact, tau vs the float golden within SPEC §4 on regular steps). The
    latency target is printed beside the measurement (MET / MISSED), not as a check."""
    from golden import numerics as nm
    from golden.tsctc import clamp_torque, control, terms
    from golden.fixed.datapath.formats import TORQUE
    robot = load_robot("panda")
    head = ("simulator", "steps", "mismatches", "tau rms err", "tau max err", "latency",
            "II", "status")
    rows, status = [], 0
    for sim in sims:
        import time
        t0 = time.time()
        rng = np.random.default_rng(seed)
        B = SUMMARY_STEPS.get(sim, 10)
        q, dq = robot.random_states(B, rng)
        t = terms(robot, q, dq)
        p_d, R_d, dx_d, ddx_d = nm.make_targets(robot, t, rng)
        words, _ = step_words(robot, q, dq, p_d, R_d, dx_d, ddx_d, nm.KP, nm.KV,
                              ts.DEFAULT_DAMPING)
        res = run_step("panda", words, sim=sim, seed=seed, robot=robot,
                       tests="timing,steps,reset_mid_step")
        bad = mismatches(res)
        errs = {}
        if "rtl" in res and len(res["rtl"]["tau"]) == B:
            sig = np.linalg.svd(t.J, compute_uv=False)[:, -1]
            ok = sig >= nm.SIGMA_OK
            ref = clamp_torque(robot, control(robot, q, dq, p_d, R_d, dx_d, ddx_d, nm.KP, nm.KV,
                                              damping=ts.DEFAULT_DAMPING))[0]
            e = np.abs(TORQUE.to_float(res["rtl"]["tau"]) - ref)[ok]
            errs = {"rms": float(np.sqrt((e ** 2).mean())), "max": float(e.max())}
        checks = bound_checks(errs, {"rms": nm.RMS_BOUND, "max": nm.MAX_BOUND})
        good = verdict(res["tests"], res["fails"], bad, checks)
        status |= not good
        tm = res.get("timing", {})
        lat = tm.get("latency", float("nan"))
        rows.append((sim, str(B), str(bad), *(check_cell(c) for c in checks),
                     f"{lat:.0f} (target {STEP_LATENCY_TARGET}: "
                     f"{'MET' if lat <= STEP_LATENCY_TARGET else 'MISSED'})",
                     f"{tm.get('ii', float('nan')):.0f}",
                     f"{'PASS' if good else 'FAIL'} ({res['tests'] - res['fails']}/"
                     f"{res['tests']} cocotb tests, {time.time() - t0:.0f} s)"))
    print(f"\nWhole control step (hw.taskspace.control_step.ControlStep), {robot.name}, seed {seed}: random "
          "states within limits, targets near them (golden.numerics.make_targets), random "
          "gaps / stalls 30 %; tau vs golden.tsctc.control (clamped) where sigma_min(J) >= "
          f"{nm.SIGMA_OK} (SPEC §4 bounds)")
    table(head, rows)
    print(f"\nOne step's latency by configuration (amaranth.sim, {robot.name}; the paper's "
          "ablation extended to the whole step; targets: full step "
          f"{STEP_LATENCY_TARGET}, gated step {GATED_LATENCY_TARGET})")
    table(("configuration", "cycles"), [(k, str(v)) for k, v in whole_step_ablation(robot)])
    skips = gate_skips(robot)
    print(f"\nGate on a smooth 1 kHz motion ({SMOOTH_STEPS} steps, threshold "
          f"{SMOOTH_THRESHOLD}; amaranth.sim, bit-exact with the model): skipped "
          + ", ".join(f"{g} {100 * x:.0f} %" for g, x in skips.items()))
    return status


GATED_LATENCY_TARGET = 230           # cycles, a step with J, M and Lambda reused (issue target)
SMOOTH_STEPS, SMOOTH_THRESHOLD = 20, 0.002


def smooth_words(robot, count, **options):
    """`count` consecutive 1 kHz steps of golden.numerics.smooth_motion, targets 1 cm off ->
    step_words."""
    from golden.numerics import smooth_motion
    from golden.tsctc import terms
    q, dq = smooth_motion(robot, count)
    # the targets need p, R and dx only; damping keeps A invertible where the motion passes a
    # singular pose (a UR arm's q_home: stretched out, wrist aligned)
    tt = terms(robot, q, dq, damping=ts.DEFAULT_DAMPING)
    return step_words(robot, q, dq, tt.p + 0.01, tt.R, tt.dx, np.zeros((count, 6)), 400.0,
                      40.0, ts.DEFAULT_DAMPING, **options)[0]


def gate_skips(robot) -> dict:
    """{group: fraction of steps that reused it} on smooth_words, RTL (amaranth.sim); raises
    if the RTL's decisions differ from the model's."""
    from golden.fixed.taskspace.gate import GROUP_NAMES
    words = smooth_words(robot, SMOOTH_STEPS, gate_on=True, threshold=SMOOTH_THRESHOLD)
    _, upd = run_spaced(robot, words)
    _, out = model_step(robot, words)
    if upd != [int(u) for u in out.updated]:
        raise AssertionError(f"gate decisions RTL {upd} != model {out.updated.tolist()}")
    bits = updated_bits(upd)
    return {g: float(1.0 - bits[:, k].mean()) for k, g in enumerate(GROUP_NAMES)}


def run_spaced(robot, words, **design):
    """ControlStep (hw.taskspace.control_step, `design` options: pipelined, reuse, lanes,
    read_ports) in amaranth.sim,
    each step offered once the previous result is out (a control loop) -> (cycles, updated)
    per step: the latency of each step on its own."""
    from amaranth.sim import Simulator
    from golden.fixed.dataflow.top import fixed_constants
    from hw.taskspace.control_step import ControlStep
    dut = ControlStep(fixed_constants(robot), **design)
    cycles, updated = [], []

    async def bench(ctx):
        sim_configure(ctx, dut, words)
        for b in range(len(words["q"])):
            sim_offer(ctx, dut, words, b)
            ctx.set(dut.steps.valid, 1)
            await ctx.tick().until(dut.steps.ready)
            ctx.set(dut.steps.valid, 0)
            cyc, upd = await ctx.tick().sample(
                dut.result.payload.cycles, dut.result.payload.updated).until(dut.result.valid)
            cycles.append(int(cyc))
            updated.append(int(upd))
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return cycles, updated


def whole_step_ablation(robot, seed=1) -> list:
    """[(configuration, cycles of one step)] in amaranth.sim: the dataflow part's switches
    (no data reuse / no pipelining), the design, the design with the gate reusing every group
    (a repeated state: its second step), and the J^T copy's ablation: the task-space register
    file's banks with a copy per operand port that reads them, or dual-ported (the design:
    hw.taskspace.control_step.READ_PORTS = 3 read ports each; one port cannot feed a product
    of two registers of one bank)."""
    from golden.tsctc import terms
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(1, rng)
    q, dq = np.repeat(q, 2, 0), np.repeat(dq, 2, 0)
    t = terms(robot, q, dq)
    args = (robot, q, dq, t.p + 0.01, t.R, t.dx, np.zeros((2, 6)), 400.0, 40.0,
            ts.DEFAULT_DAMPING)
    plain = step_words(*args)[0]
    gated = step_words(*args, gate_on=True, threshold=1.0)[0]
    rows = []
    for name, design in (("no data reuse, not pipelined", dict(reuse=False, pipelined=False)),
                         ("data reuse, not pipelined", dict(pipelined=False)),
                         ("pipelined, no data reuse", dict(reuse=False)),
                         ("data reuse and pipelined (the design)", {})):
        rows.append((name, run_spaced(robot, plain, **design)[0][0]))
    cyc, upd = run_spaced(robot, gated)
    rows.append(("the design, gate on, J, M and Lambda reused", cyc[1]))
    # The J^T copy (hw.datapath.schedule read_ports): the design gives every bank three read
    # ports (one RAM32M / RAM64M set); read_ports=None gives every operand port that reads a
    # bank its own copy, 2 a dual-ported memory per bank.
    for name, ports in (("a copy of each bank per operand port that reads it", None),
                        ("one dual-ported memory per bank", 2)):
        cyc, _ = run_spaced(robot, plain, read_ports=ports)
        cyc_gated, _ = run_spaced(robot, gated, read_ports=ports)
        rows.append((name, cyc[0]))
        rows.append((f"{name}, gate on, J, M and Lambda reused", cyc_gated[1]))
    from golden.fixed.taskspace.gate import ALL_UPDATED
    assert upd == [ALL_UPDATED, 0], upd
    return rows


def cycles_by_update(robot, law="paper") -> dict:
    """{updated bits: cycles of a step that recomputes exactly those groups, for every pattern
    the gate decides (golden.fixed.taskspace.gate.decided)} measured on
    ControlStep in amaranth.sim (the schedule is static, so a step's latency depends only on
    which groups it recomputes). Each pattern is forced through the gate's own registers: the
    groups to update get the largest impact-factor word, the others 0, threshold 0, and the
    second of two steps moves every joint."""
    import dataclasses
    from golden.fixed.taskspace.gate import ALL_UPDATED, FACTOR_BITS, GROUP_NAMES
    from golden.tsctc import terms
    q = np.stack([robot.q_home, robot.q_home + 0.01])
    dq = np.zeros_like(q)
    t = terms(robot, q, dq, damping=ts.DEFAULT_DAMPING)    # p, R, dx; q_home may be singular
    base = step_words(robot, q, dq, t.p + 0.01, t.R, t.dx, np.zeros((2, 6)), 400.0, 40.0,
                      ts.DEFAULT_DAMPING, law=law, gate_on=True, threshold=0.0)[0]
    table = {}
    for bits in range(ALL_UPDATED + 1):
        factors = tuple(tuple(((1 << FACTOR_BITS) - 1 if bits >> g & 1 else 0,) * robot.n)
                        for g in range(len(GROUP_NAMES)))
        words = {**base, "opts": dataclasses.replace(base["opts"], factors=factors)}
        cyc, upd = run_spaced(robot, words)
        want = gate_model.decided(bits)
        if upd != [ALL_UPDATED, want]:
            raise AssertionError(f"forcing pattern {bits:03b} gave {upd}, not {want:03b}")
        if want == bits:                # (a pattern the gate never decides has no entry)
            table[bits] = cyc[1]
    return table


def report_programs(robot) -> int:
    """python -m sim.run taskspace: the task-space programs of `robot` (statements,
    multiplies, issue slots with the default lanes, critical path with unlimited lanes),
    registers after allocation, DSP48E1 by lane count, and the sized words."""
    from hw.datapath.schedule import critical_path
    from hw.taskspace.control_step import TaskSpaceUnit
    tsu = TaskSpaceUnit(robot)
    tsu._MustUse__silence = True
    tsp, sch = tsu.program, tsu.sched
    names = (["poses, every group (FULL)"] + [f"poses, segment {k}" for k in ts.SEGMENTS]
             + [f"tail, law {law}" for law in ts.LAWS]
             + [f"tail before h, {law}" for law in ts.LAWS]
             + [f"tail after h, {law}" for law in ts.LAWS])
    print(f"{robot.name}: task-space unit, lanes {tsu.full_lanes} full + {tsu.const_lanes} "
          f"constant ({sch.width}-bit) + {len(sch.recip_formats)} reciprocal")
    print(f"{'program':24s} {'statements':>10s} {'multiplies':>10s} {'slots':>6s} "
          f"{'critical path':>14s}")
    for name, prog, length in zip(names, tsp.programs, sch.lengths):
        print(f"{name:24s} {len(prog.stmts):10d} {prog.macs:10d} {length:6d} "
              f"{critical_path(prog):14d}")
    print(f"registers after allocation: {len(sch.registers)} for "
          f"{len({s.dst for p in tsp.programs for s in p.stmts}) + len(tsp.inputs)} values")
    from golden.fixed.datapath.formats import IMM_BITS, dsp_cost
    from golden.numerics import reciprocal_dsp
    dsp = (tsu.full_lanes * dsp_cost(sch.width, sch.width)
           + tsu.const_lanes * dsp_cost(sch.width, IMM_BITS)
           + len(sch.recip_formats) * reciprocal_dsp())
    print(f"DSP48E1 by lane count (golden.fixed.datapath.formats.dsp_cost): {dsp}")
    print("words sized for this robot: " + (", ".join(
        f"{k} Q{f.width - 1 - f.frac}.{f.frac}" for k, f in sorted(tsp.sized.items()))
        or "the table as it is"))
    return 0


# ---- amaranth.sim helpers (tests drive ControlStep directly) -------------------------------

STEP_FIELDS = ("q", "dq", "p_d", "R_d", "dx_d", "ddx_d", "tick")


def sim_configure(ctx, dut, words):
    """Set ControlStep's configuration ports from `words` (step_words) in an amaranth.sim
    testbench; the result stream is held ready."""
    opts = words.get("opts", ts.Options())
    for k in range(ts.TASK_AXES):
        ctx.set(dut.kp[k], int(words["kp"][k]))
        ctx.set(dut.kv[k], int(words["kv"][k]))
    ctx.set(dut.damping, words["damping"])
    ctx.set(dut.law, ts.LAWS.index(opts.law))
    ctx.set(dut.kn, opts.kn)
    ctx.set(dut.gravity_free, int(opts.gravity_free))
    ctx.set(dut.rate_limit, opts.rate)
    ctx.set(dut.gate, int(opts.gate))
    ctx.set(dut.threshold, opts.threshold)
    if opts.factors is not None:
        robot = dut.consts.robot
        for k, w in enumerate(factor_registers(robot, opts)):
            ctx.set(dut.factors[k], w)
    ctx.set(dut.result.ready, 1)


def sim_offer(ctx, dut, words, b):
    """Put step b of `words` on ControlStep's steps payload (valid is the caller's)."""
    pl = dut.steps.payload
    for f in STEP_FIELDS:
        for k, v in enumerate(np.asarray(words[f][b]).ravel()):
            ctx.set(getattr(pl, f)[k], int(v))
