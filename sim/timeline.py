"""Where a step's cycles go: per-unit timeline of one state and the units' pacing, from the RTL.

    python -m sim.run timeline [--robot panda] [--unlimited-lanes] [--seed S]

Lanes: the build's (hw.datapath.lanes.dataflow_lanes: chosen per robot, then any given unit's).

`unit_pacing(robot, lanes)` (no simulation): per unit the cycles between accepting one link's
item and the next back to back (DataflowUnit.cycles_per_link, from hw.datapath.schedule.schedule of
the unit's programs), their sum over a step, and the pacer, the unit with the largest sum. No
pipeline can start steps closer together than the pacer's cycles per step: the initiation interval's
bound (`pacer_ii`).

`timeline(robot, lanes)` (amaranth.sim of hw.dataflow.top.Dataflow, one seeded state within
limits): for every unit the cycle, counted from the state's acceptance, at which each link's
item leaves it (output valid and ready), and the cycle the result is valid (= the latency).

`unlimited_lanes(robot)`: per unit the full-lane count beyond which hw.datapath.schedule.schedule
gives no shorter program for any link (so more multipliers cannot help: the dependency chains bound
the schedule); `--unlimited-lanes` runs the timeline with those lanes.
"""
from __future__ import annotations

import numpy as np

from hw.datapath.lanes import dataflow_lanes

UNITS = ("pose", "velocity", "acceleration", "force", "torque", "end_effector")
TRACED = ("sincos",) + UNITS[:5] + ("line_buffer", "end_effector")


def _unit(robot, name, lanes, overlap=True):
    from hw.dataflow import acceleration, end_effector, force, pose, torque, velocity
    cls = {"pose": pose.PoseUnit, "velocity": velocity.VelocityUnit,
           "acceleration": acceleration.AccelerationUnit, "force": force.ForceUnit,
           "torque": torque.TorqueUnit, "end_effector": end_effector.EndEffectorUnit}[name]
    unit = cls(robot, lanes, overlap)
    unit._MustUse__silence = True          # built for its schedule only, never elaborated
    return unit


def unit_pacing(robot, lanes=None, pipelined=True) -> dict:
    """{unit: (cycles_per_link list in program order, cycles per step)} of the dataflow units."""
    lanes = dataflow_lanes(robot, lanes)
    out = {}
    for name in UNITS:
        cpl = list(_unit(robot, name, lanes[name], pipelined).cycles_per_link)
        out[name] = (cpl, sum(cpl))
    return out


def pacer_ii(robot, lanes=None) -> tuple[str, int]:
    """(unit, cycles per step) of the slowest unit: the least possible initiation interval of the
    pipelined build (each unit takes a step's links one after another)."""
    pacing = unit_pacing(robot, lanes)
    name = max(pacing, key=lambda k: pacing[k][1])
    return name, pacing[name][1]


def unlimited_lanes(robot, limit=32) -> dict:
    """{unit: full lanes} from which more full lanes shorten no link's program (hw.datapath.engine)."""
    from hw.datapath.schedule import schedule
    out = {}
    for name in UNITS:
        spec = _unit(robot, name, 1).spec
        best = schedule(spec, limit, overlap=True).lengths
        out[name] = next(k for k in range(1, limit + 1)
                         if schedule(spec, k, overlap=True).lengths == best)
    return out


def timeline(robot, lanes=None, seed=1) -> dict:
    """Per traced unit {link: cycle its item left}, plus "result": latency, for one state."""
    from amaranth.hdl import Fragment
    from amaranth.sim import Simulator

    from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
    from hw.dataflow.top import Dataflow
    K = fixed_constants(robot)
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(1, rng)
    qf, dqf, _ = quantize_states(q, dq)
    dut = Dataflow(K, lanes=lanes)
    frag = Fragment.get(dut, None)        # elaborated once, so the units' ports are reachable
    units = {name: sub.origins[0] for sub, name, *_ in frag.subfragments if name in TRACED}
    events = {name: {} for name in TRACED}
    out = {}

    async def bench(ctx):
        for i in range(K.n):
            ctx.set(dut.states.payload.q[i], int(qf[0, i]))
            ctx.set(dut.states.payload.dq[i], int(dqf[0, i]))
        ctx.set(dut.states.valid, 1)
        ctx.set(dut.result.ready, 1)
        start = None
        for cycle in range(5000):
            if start is None and ctx.get(dut.states.ready):
                start = cycle
            for name, u in units.items():
                if ctx.get(u.o.valid) and ctx.get(u.o.ready):
                    events[name].setdefault(int(ctx.get(u.o.payload.meta.link)), cycle - start)
            if ctx.get(dut.result.valid):
                out["result"] = cycle - start
                out["hw_cycles"] = int(ctx.get(dut.result.payload.cycles))
                out["h"] = [int(x) for x in ctx.get(dut.result.payload.h)]
                return
            await ctx.tick()
            if start is not None:
                ctx.set(dut.states.valid, 0)

    sim = Simulator(frag)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    model = run_dataflow(K, qf, dqf)
    out["bit_exact"] = out.get("h") == [int(x) for x in model["h"][0]]
    out.update(events)
    return out


def report(robot, unlimited=False, seed=1):
    lanes = None
    if unlimited:
        full = unlimited_lanes(robot)
        lanes = {k: (v, 0) for k, v in full.items()}
        print(f"unlimited lanes: full lanes per unit beyond which no program gets shorter "
              f"{full}")
    used = dataflow_lanes(robot, lanes)
    print(f"{robot.name} (n={robot.n}), lanes {used}, one state (seed {seed}), amaranth.sim")
    t = timeline(robot, lanes, seed)
    print("unit          cycle each link's item leaves it (link: cycle, from the state's acceptance)")
    for name in TRACED:
        ev = t[name]
        print(f"{name:13s} " + ", ".join(f"{k}: {v}" for k, v in sorted(ev.items(),
                                                                        key=lambda kv: kv[1])))
    print(f"result valid at {t['result']} (hw cycles counter {t['hw_cycles']}), h bit-exact "
          f"against the model: {t['bit_exact']}")
    pacing = unit_pacing(robot, lanes)
    print("cycles between back-to-back links per unit (program order), per step:")
    for name, (cpl, total) in pacing.items():
        print(f"  {name:13s} {min(cpl)}-{max(cpl)} {cpl} = {total} per step")
    name, ii = pacer_ii(robot, lanes)
    print(f"pacer: {name}, {ii} cycles per step (least possible II)")
    from hw.datapath.lanes import lanes_dsp, predict
    b = burst(robot, lanes, seed=seed)
    model = predict(robot, lanes)
    print(f"burst of 3 states: latency {b['latency']}, II {b['ii']} (lane chooser's pipeline "
          f"model: {model['latency']}, {model['ii']}), bit-exact {b['bit_exact']}; "
          f"{lanes_dsp(used)} DSP48E1 in MAC lanes")
    return 0 if (t["bit_exact"] and t["result"] == t["hw_cycles"] and b["bit_exact"]
                 and (b["latency"], b["ii"]) == (model["latency"], model["ii"])) else 1


def burst(robot, lanes=None, states=3, seed=1, **design) -> dict:
    """amaranth.sim of hw.dataflow.top.Dataflow(lanes=lanes, **design) on `states` seeded states offered
    back to back (result always ready): {"latency": the first result's hw cycle counter (a
    state alone: the later ones queue behind it), "results": cycle of each result from the
    first acceptance, "ii": largest interval between consecutive results, "bit_exact": every
    output == the fixed model}."""
    from amaranth.sim import Simulator

    from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
    from hw.dataflow.top import Dataflow
    K = fixed_constants(robot)
    q, dq = robot.random_states(states, np.random.default_rng(seed))
    qf, dqf, _ = quantize_states(q, dq)
    dut = Dataflow(K, lanes=lanes, **design)
    got, cycles = [], []

    async def bench(ctx):
        ctx.set(dut.result.ready, 1)
        b, first = 0, None
        for cycle in range(5000 * states):
            if b < states:
                for i in range(K.n):
                    ctx.set(dut.states.payload.q[i], int(qf[b, i]))
                    ctx.set(dut.states.payload.dq[i], int(dqf[b, i]))
                ctx.set(dut.states.valid, 1)
                if ctx.get(dut.states.ready):
                    first = cycle if first is None else first
                    b += 1
            else:
                ctx.set(dut.states.valid, 0)
            if ctx.get(dut.result.valid):
                p = ctx.get(dut.result.payload)
                got.append({"p": list(p.p), "R": list(p.R), "dx": list(p.dx),
                            "dJdq": list(p.dJdq), "h": list(p.h), "flags": p.flags,
                            "cycles": p.cycles})
                cycles.append(cycle - first)
                if len(got) == states:
                    return
            await ctx.tick()

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    model = run_dataflow(K, qf, dqf)
    exact = len(got) == states and all(
        r["p"] == list(model["p"][b]) and r["R"] == list(model["R"][b].ravel())
        and r["dx"] == list(model["dx"][b]) and r["dJdq"] == list(model["dJdq"][b])
        and r["h"] == list(model["h"][b]) and r["flags"] == model["flags"][b]
        for b, r in enumerate(got))
    gaps = [b - a for a, b in zip(cycles, cycles[1:])]
    return {"latency": got[0]["cycles"] if got else None, "results": cycles,
            "ii": max(gaps) if gaps else None, "bit_exact": exact}
