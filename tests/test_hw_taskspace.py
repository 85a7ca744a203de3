"""Task-space RTL in amaranth.sim (fast): the whole control step, the reciprocal lane and the
engine's reciprocal products, each bit-exact against the fixed model."""
import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.datapath import reciprocal as recip
from golden.fixed.taskspace import control_step as ts
from golden.fixed.dataflow.top import fixed_constants
from golden.fixed.datapath.formats import FLAG_TAU_CLAMPED
from golden.fixed.datapath.program import UnitBuilder, UnitSpec, execute, pack_reciprocal
from golden.robot import load_robot
from golden.tsctc import terms
from hw.datapath.engine import DataflowUnit
from hw.datapath.reciprocal import LATENCY, ReciprocalLane
from hw.datapath.regfile import FF, Bypass
from hw.datapath.schedule import B_REG
from hw.taskspace.control_step import ControlStep, TaskSpaceUnit
from sim.step import model_step, sim_configure, sim_offer, step_words
from sim.vectors import general_arm_urdf, light_wrist_urdf

SEED = 8080


def run_control_step(robot, words, cycles=4000, options=None, counters=False, monitor=None,
                     **design):
    """Drive ControlStep in amaranth.sim with every step back to back -> results (dicts;
    counters: with the gate's update / skip counters as they are when the result is out).
    words["targets_from"] 1: words["segment"] is loaded first and the ticks select targets.
    monitor: an async fn(ctx, dut) run beside as a background testbench.
    design: ControlStep's constructor options (e.g. taps=False)."""
    opts = options or ts.Options()
    dut = ControlStep(fixed_constants(robot), **design)
    B = len(words["q"])
    got = []

    async def bench(ctx):
        sim_configure(ctx, dut, {**words, "opts": opts})
        if words.get("targets_from"):
            for k, v in words["segment"].items():
                ctx.set(getattr(dut.segment.payload, k), int(v))
            ctx.set(dut.segment.valid, 1)
            await ctx.tick().until(dut.segment.ready)
            ctx.set(dut.segment.valid, 0)
            ctx.set(dut.targets_from, 1)
        for b in range(B):
            sim_offer(ctx, dut, words, b)
            ctx.set(dut.steps.valid, 1)
            await ctx.tick().until(dut.steps.ready)
            ctx.set(dut.steps.valid, 0)

    async def collect(ctx):
        """Takes every result (result.ready is held high) while steps are still being sent."""
        for _ in range(cycles * B):
            await ctx.tick()
            if ctx.get(dut.result.valid):
                r = dut.result.payload
                got.append({"tau": [int(x) for x in ctx.get(r.tau)],
                            "flags": ctx.get(r.flags), "cycles": ctx.get(r.cycles),
                            "updated": ctx.get(r.updated), "expired": ctx.get(r.expired),
                            "early": ctx.get(r.early),
                            **{f: ctx.get(getattr(r.regs, f)) for f in dut.tsu.out_fields}})
                if counters:
                    got[-1]["updates"] = [int(x) for x in ctx.get(dut.updates)]
                    got[-1]["skips"] = [int(x) for x in ctx.get(dut.skips)]
                if len(got) == B:
                    break
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.add_testbench(collect)
    if monitor is not None:
        async def watch(ctx):
            await monitor(ctx, dut)
        sim.add_testbench(watch, background=True)
    sim.run()
    return got, dut


def steps_for(robot, count, rng, far=False):
    q, dq = robot.random_states(count, rng)
    t = terms(robot, q, dq)
    offset = 0.5 if far else 0.01          # far: a target 0.5 m away saturates the clamp
    return step_words(robot, q, dq, t.p + offset, t.R, t.dx * 0.5, rng.normal(size=(count, 6)),
                      400.0, 40.0, ts.DEFAULT_DAMPING)[0]


@pytest.mark.parametrize("arm", ["panda", "ur5", "general", "light_wrist"])
def test_control_step_is_bit_exact_in_amaranth_sim(arm, tmp_path):
    urdf = {"general": general_arm_urdf, "light_wrist": light_wrist_urdf}.get(arm)
    robot = (load_robot(urdf(tmp_path), ee_frame="panda_hand_tcp") if urdf
             else load_robot(arm))
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    words = steps_for(robot, 2, rng)
    _, out = model_step(robot, words)
    got, dut = run_control_step(robot, words)
    assert len(got) == 2
    for b, r in enumerate(got):
        assert r["tau"] == [int(x) for x in out.tau[b]]
        assert r["flags"] == int(out.flags[b])
        for f in dut.tsu.out_fields:
            assert r[f] == int(out.regs[f][b]), f
    assert got[0]["cycles"] > dut.tsu.sched.lengths[0]     # at least the task-space program


def test_a_step_without_taps_gives_the_same_results_and_cycles_gated_or_not():
    """taps=False (the host top's build: result.regs only what the output stage reads) gives
    the torques, flags, cycles and decisions of the default build, == the model, on gated
    steps (J, M, Lambda reused from their registers) and full ones; and it exposes only tau,
    gravity and Lambda's diagonal."""
    from hw.taskspace.control_step import output_stage_registers
    from sim.step import smooth_words
    robot = load_robot("panda")
    words = smooth_words(robot, 6, gate_on=True, threshold=0.004)
    _, out = model_step(robot, words)
    assert len(set(out.updated.tolist())) > 1, "no gated step among them"
    full, _ = run_control_step(robot, words, options=words["opts"])
    bare, dut = run_control_step(robot, words, options=words["opts"], taps=False)
    keys = ("tau", "flags", "cycles", "updated", "expired", "early")
    assert [{k: r[k] for k in keys} for r in bare] == [{k: r[k] for k in keys} for r in full]
    assert [r["tau"] for r in bare] == [[int(x) for x in row] for row in out.tau]
    assert set(dut.tsu.out_fields) == set(output_stage_registers(dut.tsu.program))
    print("cycles", [r["cycles"] for r in bare], "updated", [r["updated"] for r in bare])


def test_the_link_banks_are_not_written_while_an_item_runs():
    """ControlStep's task-space unit keeps every link's pose words and dq in its input banks
    (link_banks, banked_link_inputs), written as the poses are gathered; the tail reads some
    of them (the joint axes) after the next step has entered the dataflow part, so the
    gather waits until no item issues (StepSequencer.banks_free). On back-to-back steps,
    full and gated, every bank write happens outside every item's run (from acceptance to
    result), each step's gather does write them, and every torque == the model."""
    from golden.fixed.taskspace.control_step import TAIL
    from hw.datapath.regfile import registers_read
    from sim.step import smooth_words
    robot = load_robot("panda")
    words = smooth_words(robot, 6, gate_on=True, threshold=0.004)
    _, out = model_step(robot, words)
    seen = {"items": 0, "writes": 0, "inside": 0}

    async def monitor(ctx, dut):
        tsu = dut.tsu
        running = False
        while True:
            if ctx.get(tsu.bank_write.en):
                seen["writes"] += 1
                seen["inside"] += running
            if ctx.get(tsu.o.valid):
                running = False
            if ctx.get(tsu.i.valid) and ctx.get(tsu.i.ready):
                running, seen["items"] = True, seen["items"] + 1
            await ctx.tick()
    got, dut = run_control_step(robot, words, options=words["opts"], taps=False,
                                monitor=monitor)
    tsu = dut.tsu
    index = {r: k for k, r in enumerate(tsu.sched.registers)}
    tail = set().union(*(registers_read(tsu.sched, k, tsu.lanes)
                         for k in range(TAIL, len(tsu.sched.slots))))
    assert any(index[f] in tail for f in tsu.banked_inputs)     # the tail reads the banks
    # the banks are written (the check can see a write), never while an item runs
    assert seen["items"] >= 12 and seen["writes"] >= 6 * robot.n and seen["inside"] == 0, seen
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]


def test_a_step_takes_its_gains_as_they_were_at_its_acceptance_and_items_hold_while_they_wait():
    """kp, kv, damping and kn change at random cycles while two steps run back to back and
    the result is held back (so the second step's items wait for the task-space unit): each
    task-space item's words hold while it waits (a stream source), and each step's torques
    == the model's with the registers as they were in the cycle the step was accepted."""
    from dataclasses import replace
    from golden.fixed.taskspace.control_step import DAMPING, GAIN
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 5)
    print(f"seed {SEED + 5}")
    words = steps_for(robot, 2, rng)
    opts = ts.Options(law="joint-bias", kn=GAIN.to_fixed(10.0)[0].item())
    words["opts"] = opts
    configs = [(tuple(int(x) for x in words["kp"]), tuple(int(x) for x in words["kv"]),
                int(words["damping"]), opts.kn),
               (tuple(int(x) // 2 + 1 for x in words["kp"]),
                tuple(int(x) * 2 for x in words["kv"]),
                int(DAMPING.to_fixed(0.05)[0]), GAIN.to_fixed(3.0)[0].item())]
    dut = ControlStep(fixed_constants(robot), taps=False)
    tsu = dut.tsu
    held_fields = [f for f in tsu.in_fields if f not in tsu.banked_inputs]
    taken, got, seen = [], [], {"waits": 0, "changed": 0}

    def set_config(ctx, c):
        kp, kv, damping, kn = configs[c]
        for k in range(ts.TASK_AXES):
            ctx.set(dut.kp[k], kp[k])
            ctx.set(dut.kv[k], kv[k])
        ctx.set(dut.damping, damping)
        ctx.set(dut.kn, kn)

    async def bench(ctx):
        sim_configure(ctx, dut, words)
        ctx.set(dut.result.ready, 0)
        c = 0
        for b in range(2):
            sim_offer(ctx, dut, words, b)
            ctx.set(dut.steps.valid, 1)
            while True:
                if rng.random() < 0.2:
                    c = 1 - c
                    set_config(ctx, c)
                if ctx.get(dut.steps.ready):
                    taken.append(c)
                    await ctx.tick()
                    break
                await ctx.tick()
            ctx.set(dut.steps.valid, 0)
        for _ in range(6000):               # keep changing them while the steps run
            if rng.random() < 0.2:
                c = 1 - c
                set_config(ctx, c)
            await ctx.tick()

    async def collect(ctx):
        stalled = 0
        while len(got) < 2:
            # the first result is held back 300 cycles, the next ones at random
            ready = stalled >= 300 if not got else rng.random() < 0.5
            ctx.set(dut.result.ready, int(ready))
            if ctx.get(dut.result.valid):
                stalled += 1
                if ready:
                    got.append([int(x) for x in ctx.get(dut.result.payload.tau)])
            await ctx.tick()

    async def watch(ctx):
        last = None
        while True:
            waiting = ctx.get(tsu.i.valid) and not ctx.get(tsu.i.ready)
            now = [ctx.get(getattr(tsu.i.payload, f)) for f in held_fields]
            live = [ctx.get(dut.kp[0]), ctx.get(dut.damping)]
            if last is not None:
                assert now == last[0], "an item's words changed while it waited"
                seen["waits"] += 1
                seen["changed"] += live != last[1]
            last = (now, live) if waiting else None
            await ctx.tick()
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench, background=True)
    sim.add_testbench(collect)
    sim.add_testbench(watch, background=True)
    sim.run()
    # the registers did change while an item waited: the check could see a change
    assert seen["waits"] > 0 and seen["changed"] > 0, seen

    def model_tau(b, c):
        kp, kv, damping, kn = configs[c]
        one = {k: (v[b:b + 1] if isinstance(v, np.ndarray) and len(v) == 2 else v)
               for k, v in words.items()}
        one.update(kp=np.array(kp), kv=np.array(kv), damping=damping, opts=replace(opts, kn=kn))
        return [int(x) for x in model_step(robot, one)[1].tau[0]]
    assert got == [model_tau(b, c) for b, c in enumerate(taken)], taken
    # each step's registers matter: with the other set its torques would differ
    assert all(got[b] != model_tau(b, 1 - c) for b, c in enumerate(taken))
    print("configs at acceptance", taken, seen)


def test_the_static_bypass_takes_each_lane_result_in_the_cycle_it_is_written_back():
    """The task-space register file's bypass is chosen by the microcode (hw/datapath/
    regfile.py, static bypass): watched in the RTL on full and gated steps back to back, every
    operand read that selects a lane's result does so while that lane writes the very register
    read back, and no read of a bank happens while its lane writes that register (it would
    read the stale word). Both cases occur, and every torque == the model."""
    from sim.step import smooth_words
    robot = load_robot("panda")
    words = smooth_words(robot, 3, gate_on=True, threshold=0.004)
    _, out = model_step(robot, words)
    seen = {"bypass": 0, "bank": 0, "wrong": []}

    async def monitor(ctx, dut):
        tsu = dut.tsu
        plan, lanes = tsu.plan, tsu.lane_units
        reg_bits = max(1, (len(tsu.sched.registers) - 1).bit_length())
        while True:
            writing = {w: ctx.get(lane.result.payload.dst) & ((1 << reg_bits) - 1)
                       for w, lane in enumerate(lanes) if ctx.get(lane.result.valid)}
            for (lane, name), ins in tsu.operand_probes:
                if not (ctx.get(lanes[lane].op.valid) and plan.groups.get((lane, name))):
                    continue
                if name == "a" and lane < tsu.lanes and ctx.get(ins.a_imm):
                    continue
                if name == "b" and ctx.get(ins.b_mode) != B_REG:
                    continue
                group = plan.groups[(lane, name)][ctx.get(getattr(ins, f"{name}_sel"))]
                reg = ctx.get(getattr(ins, name))
                if isinstance(group, Bypass):
                    seen["bypass"] += 1
                    if writing.get(group.lane) != reg:
                        seen["wrong"].append(("bypass", lane, name, reg))
                elif group != FF:
                    seen["bank"] += 1
                    if writing.get(group) == reg:
                        seen["wrong"].append(("stale", lane, name, reg))
            await ctx.tick()
    got, dut = run_control_step(robot, words, options=words["opts"], taps=False,
                                monitor=monitor)
    assert dut.tsu.plan.static_bypass
    assert seen["bypass"] > 100 and seen["bank"] > 100 and not seen["wrong"], seen
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]


def test_torque_clamp_flags_and_holds_the_limit():
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 1)
    words = steps_for(robot, 1, rng, far=True)
    _, out = model_step(robot, words)
    assert out.flags[0] & FLAG_TAU_CLAMPED, "the far target must drive tau past its limits"
    got, _ = run_control_step(robot, words)
    lim = ts.tau_limit(robot)
    assert got[0]["tau"] == [int(x) for x in out.tau[0]]
    assert got[0]["flags"] & FLAG_TAU_CLAMPED
    assert all(abs(t) <= m for t, m in zip(got[0]["tau"], lim))


def test_reciprocal_lane_packs_the_floating_form_and_flags_pivots():
    src = ts.A_TS
    rng = np.random.default_rng(SEED + 2)
    bits = rng.integers(1, src.width - 1, 60)
    xs = [int(rng.integers(1 << (b - 1), 1 << b)) for b in bits] + [0, -5, 1, src.max_int]
    mant, expo, fl = recip.reciprocal_float(np.array(xs, dtype=object), src.width, src.frac)
    want = pack_reciprocal(mant, expo)
    dut = ReciprocalLane(src, 48, 8)
    got = []

    async def bench(ctx):
        def sample():
            if ctx.get(dut.result.valid):
                r = dut.result.payload
                got.append((ctx.get(r.value), ctx.get(r.pivot), ctx.get(r.dst)))
        for k, x in enumerate(xs):
            ctx.set(dut.op.payload.a, x)
            ctx.set(dut.op.payload.dst, k % 256)
            ctx.set(dut.op.valid, 1)
            await ctx.tick()
            sample()
        ctx.set(dut.op.valid, 0)
        for _ in range(LATENCY + 2):
            await ctx.tick()
            sample()
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert [g[0] for g in got] == [int(w) for w in want]
    assert [g[1] for g in got] == [int((f & recip.NONPOSITIVE) != 0) for f in fl]
    assert [g[2] for g in got] == [k % 256 for k in range(len(xs))]


def test_engine_reciprocal_products_round_like_the_model_including_left_shifts():
    # a * (1/x) with x over its whole range: the exponent moves the rounding point past the
    # statement's shift for the smallest x (a left shift), which the lane must do too.
    # (Inputs arrive as 32-bit stream words.)
    from golden.fixed.datapath.formats import QFormat
    fa, fy = QFormat("in", frac=28), QFormat("fine", frac=45, width=48)   # shift 33+28-45
    b = UnitBuilder({"x": fa, "a": fa})
    b.recip("r", "x")
    b.stmt("y", fy, [("a", "r")])
    b.stmt("z", fy, [(0.75, "r")])              # a constant times a reciprocal
    prog = b.program(["y", "z"])
    spec = UnitSpec(name="t", inputs={"x": fa, "a": fa}, outputs={"y": fy, "z": fy},
                    carry={}, carry_fmt={}, programs=[prog], link_order=[0])
    rng = np.random.default_rng(SEED + 3)
    bits = rng.integers(1, fa.width - 1, 40)
    xs = [int(rng.integers(1 << (k - 1), 1 << k)) for k in bits] + [1, 2, 3, -7]
    aa = [int(v) for v in rng.integers(-(1 << 12), 1 << 12, len(xs))]
    regs, sat = execute(prog, {"x": np.array(xs), "a": np.array(aa)}, len(xs))
    assert 0 < sat.sum() < len(xs)              # some saturate, most do not
    assert any(prog.stmts[1].shift - e < 0 for e in recip.reciprocal_float(
        np.array(xs, dtype=object), fa.width, fa.frac)[1]), "no left shift exercised"
    dut = DataflowUnit(spec, 1, ["x", "a"], ["y", "z"], lanes=1, overlap=False,
                       allocate=True)
    got = []

    async def bench(ctx):
        ctx.set(dut.o.ready, 1)
        for x, a in zip(xs, aa):
            ctx.set(dut.i.payload.x, x)
            ctx.set(dut.i.payload.a, a)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.i.valid, 0)
            await ctx.tick().until(dut.o.valid)
            got.append((ctx.get(dut.o.payload.y), ctx.get(dut.o.payload.z)))
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert [g[0] for g in got] == [int(v) for v in regs["y"]]
    assert [g[1] for g in got] == [int(v) for v in regs["z"]]


def test_flags_of_the_poses_program_reach_the_steps_result():
    # damping 0 at the most singular poses of a batch: Lambda saturates in program 0 (the
    # poses-only program, whose own output item the top drops) while the tail does not
    # saturate; the step's result must still carry FLAG_OVERFLOW
    from golden.fixed.datapath.formats import FLAG_OVERFLOW
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 4)
    q, dq = robot.random_states(2000, rng)
    t = terms(robot, q, dq)
    sig = np.linalg.svd(t.J, compute_uv=False)[:, -1]
    pick = np.argsort(sig)[:40]
    words, _ = step_words(robot, q[pick], dq[pick] * 0, t.p[pick], t.R[pick],
                          np.zeros((40, 6)), np.zeros((40, 6)), 0.0, 0.0, 0.0)
    df, out = model_step(robot, words)
    tsp = ts.build_program(robot)
    regs = ts.input_words(tsp, df, words["p_d"], words["R_d"].reshape(-1, 3, 3),
                          words["dx_d"], words["ddx_d"], np.broadcast_to(words["kp"], (40, 6)),
                          np.broadcast_to(words["kv"], (40, 6)), np.zeros(40, dtype=np.int64))
    regs, sat0 = execute(tsp.programs[0], dict(regs), 40)
    _, sat1 = execute(tsp.programs[ts.TAIL], regs, 40)
    only0 = np.flatnonzero(sat0 & ~sat1)
    assert len(only0), "no state saturates in program 0 alone"
    b = int(only0[0])
    one = {k: (v[b:b + 1] if k in ("q", "dq", "p_d", "R_d", "dx_d", "ddx_d") else v)
           for k, v in words.items()}
    _, out1 = model_step(robot, one)
    assert out1.flags[0] & FLAG_OVERFLOW
    got, _ = run_control_step(robot, one)
    assert got[0]["flags"] == int(out1.flags[0])


@pytest.mark.parametrize("law,kn,gravity_free,rate", [("joint-bias", 10.0, False, None),
                                                     ("paper", 10.0, True, 0.05)])
def test_laws_null_space_damping_gravity_free_and_rate_limit_are_bit_exact(law, kn,
                                                                        gravity_free, rate):
    from golden.fixed.datapath.formats import FLAG_RATE_LIMITED
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 6)
    q, dq = robot.random_states(3, rng)
    t = terms(robot, q, dq)
    words, _ = step_words(robot, q, dq, t.p + 0.01, t.R, t.dx * 0.5, rng.normal(size=(3, 6)),
                          400.0, 40.0, ts.DEFAULT_DAMPING, law=law, kn=kn,
                          gravity_free=gravity_free, rate_limit=rate)
    _, out = model_step(robot, words)
    got, dut = run_control_step(robot, words, options=words["opts"])
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]
    assert [r["flags"] for r in got] == [int(f) for f in out.flags]
    if rate:       # from 0 after reset, 0.05 N m a step: every step is limited
        assert all(f & FLAG_RATE_LIMITED for f in out.flags)


def test_targets_from_the_trajectory_unit_are_bit_exact():
    """targets_from 1: the step's targets are the trajectory unit's at its tick (before,
    inside and after the segment: early / expired in the result), bit-exact."""
    from golden.fixed.taskspace.trajectory import pack_segment
    from sim.step import with_trajectory
    from tests.test_trajectory_fixed import random_segment
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 9)
    seg = random_segment(rng, duration=0.05)
    packed = pack_segment(seg)
    t0 = int(packed["t0_tick"])
    ticks = [t0 - 3, t0 + 10, t0 + 40, t0 + 80]
    words = with_trajectory(steps_for(robot, len(ticks), rng), packed, ticks)
    _, out = model_step(robot, words)
    assert list(out.early) == [True, False, False, False]
    assert list(out.expired) == [False, False, False, True]
    got, dut = run_control_step(robot, words)
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]
    assert [r["flags"] for r in got] == [int(f) for f in out.flags]
    assert [r["early"] for r in got] == [int(x) for x in out.early]
    assert [r["expired"] for r in got] == [int(x) for x in out.expired]
    for f in dut.tsu.out_fields:
        assert [r[f] for r in got] == [int(v) for v in out.regs[f]], f


def _two_port_reads(tsu):
    """(program, slot, (read key, register), (read key, register), plan): in the FULL or the
    paper law's TAIL program (a full step runs both), two operand reads take two different J
    registers of one lane's bank in the same slot, through two of its read ports (no bypass),
    or None. A read key is (program, lane, slot, "a" | "b")."""
    from hw.datapath.regfile import RegisterPlan, _reads
    sch = tsu.sched
    plan = RegisterPlan.of(sch, tsu.lanes, static_bypass=True, read_ports=tsu.read_ports)
    j_regs = {sch.registers.index(tsu.program.resolve(x)[0]) for x in tsu.program.outputs["J"]}
    for k in (ts.FULL, ts.TAIL):
        for slot in range(sch.lengths[k]):
            by_bank = {}
            for lane, prog in enumerate(sch.slots[k]):
                ins = prog[slot]
                if ins is None:
                    continue
                for (_, name), reg in _reads(ins, lane, tsu.lanes):
                    key = (k, lane, slot, name)
                    if reg in j_regs and key in plan.port_of:
                        by_bank.setdefault(plan.writer_of[reg], []).append((key, reg))
            for reads in by_bank.values():
                if len({r for _, r in reads}) >= 2:
                    first = reads[0]
                    return k, slot, first, next(x for x in reads if x[1] != first[1]), plan
    return None


def test_two_read_ports_of_a_j_bank_are_read_at_two_addresses_in_one_cycle():
    """The separate J^T copy (paper Sec. 4.2), as the RAM register file builds it: each
    lane's bank has READ_PORTS read ports (the three read addresses of one RAM32M / RAM64M,
    whose LUTs are copies of the bank written in the same pass). In a full step two operand
    ports read two different J entries from one bank in the same slot; in the RTL
    (amaranth.sim) two of the bank's read ports present those two addresses in that cycle and
    deliver both values (== the J the step outputs). read_ports=1 (one port per bank) cannot
    even feed a product of two registers of one bank (refused); with read_ports=2 (a
    dual-ported memory per bank, the ablation) no slot reads more than two registers of a
    bank."""
    from hw.datapath.regfile import BankPort, RegisterPlan, _reads
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 5)
    print(f"seed {SEED + 5}")
    words = steps_for(robot, 1, rng)
    dut = ControlStep(fixed_constants(robot))
    found = _two_port_reads(dut.tsu)
    assert found is not None, "no slot reads two J entries of one bank"
    program, slot, (k1, r1), (k2, r2), plan = found
    bank = plan.writer_of[r1]
    ports = BankPort(bank, plan.port_of[k1]), BankPort(bank, plan.port_of[k2])
    assert ports[0] != ports[1]
    seen = {}

    async def bench(ctx):
        sim_configure(ctx, dut, {**words, "opts": ts.Options()})
        sim_offer(ctx, dut, words, 0)
        ctx.set(dut.steps.valid, 1)
        await ctx.tick().until(dut.steps.ready)
        ctx.set(dut.steps.valid, 0)

    async def watch(ctx):
        tsu = dut.tsu
        rp = {(b, p): r for b, p, r in tsu.bank_probes}
        accepted = None
        for cycle in range(4000):
            if accepted is None and ctx.get(tsu.i.valid) and ctx.get(tsu.i.ready) \
                    and ctx.get(tsu.i.payload.meta.link) == program:
                accepted = cycle
            if accepted is not None and cycle == accepted + 1 + slot:
                seen["reads"] = [(ctx.get(rp[(bank, p)].addr), ctx.get(rp[(bank, p)].data))
                                 for p in ports]
            if ctx.get(dut.result.valid):
                seen["J"] = {r: ctx.get(getattr(dut.result.payload.regs,
                                                dut.tsu.sched.registers[r])) for r in (r1, r2)}
                return
            await ctx.tick()

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.add_testbench(watch)
    sim.run()
    assert seen["reads"] == [(plan.loc[(r1, bank)], seen["J"][r1]),
                             (plan.loc[(r2, bank)], seen["J"][r2])]
    assert seen["J"][r1] != seen["J"][r2]
    with pytest.raises(ValueError, match="cannot fetch both"):
        TaskSpaceUnit(robot, read_ports=1)._MustUse__silence = True
    two = TaskSpaceUnit(robot, read_ports=2)
    two._MustUse__silence = True
    sch, plan2 = two.sched, RegisterPlan.of(two.sched, two.lanes)
    for k, prog in enumerate(sch.slots):
        for slot in range(sch.lengths[k]):
            regs = {}
            for lane, lane_slots in enumerate(prog):
                if lane_slots[slot] is not None:
                    for _, reg in _reads(lane_slots[slot], lane, two.lanes):
                        if reg in plan2.writer_of:
                            regs.setdefault(plan2.writer_of[reg], set()).add(reg)
            assert all(len(v) <= 2 for v in regs.values()), (k, slot)


@pytest.mark.parametrize("wait", [0, 9])
def test_the_gather_waits_while_the_link_banks_are_busy(wait):
    """StepSequencer: the gather (which writes the task-space unit's link banks) starts 2
    cycles after poses_done when banks_free is high, and while banks_free is low it does not
    start, however long that is; then it writes links 0 .. n-1, one a cycle."""
    from hw.taskspace.step_sequencer import StepSequencer
    n = 3
    dut = StepSequencer(n)
    seen = []

    async def bench(ctx):
        ctx.set(dut.room, 1)
        ctx.set(dut.steps_valid, 1)
        await ctx.tick().until(dut.accept)
        ctx.set(dut.steps_valid, 0)
        ctx.set(dut.banks_free, 0)
        ctx.set(dut.poses_done, 1)
        await ctx.tick()
        ctx.set(dut.poses_done, 0)
        for cycle in range(1, 2 + wait + n + 3):
            if cycle == 1 + wait:
                ctx.set(dut.banks_free, 1)
            seen.append((cycle, ctx.get(dut.gather), ctx.get(dut.gather_link)))
            await ctx.tick()
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    writes = [(cycle, link) for cycle, gather, link in seen if gather]
    assert writes == [(2 + wait + k, k) for k in range(n)], seen
