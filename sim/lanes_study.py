"""The whole step's DSP48E1 split between the dataflow units' lanes and the task-space unit's
lanes (issue 8: "the same targets on every supported arm ... within the DSP budget").

    python -m sim.lanes_study [--robot tilted] [--budgets 54,56,...] [--measure 60,84]
                              [--json OUT.json]

Per dataflow budget B (DSP48E1 of the dataflow units' lanes), the task-space unit gets what is
left of the accelerator's 122: 122 - B - the end-effector unit's extra lanes in a whole step
(hw.datapath.lanes.STEP_EXTRA_LANES) - the gate's multiplier - the trajectory unit (hw.registry).

- Dataflow lanes for B: the best (pipeline model: latency, II, DSP) of
  hw.datapath.lanes.choose_lanes(robot, budget_dsp=B), of a greedy removal from a rich lane
  set (every unit RICH lanes, then the lane whose removal costs least latency, one at a time)
  and of the chooser's local search started from that greedy point. h = the dataflow part's
  latency, t_poses = the cycle the last link's pose leaves the pose unit (the pipeline model,
  hw.datapath.lanes.pipeline_cycles, checked against the RTL by tests/test_hw_lanes.py).
- Task-space lanes: every (full, constant) with full <= 10, constant <= 4 within what is
  left, scheduled (hw.datapath.schedule.schedule, the RTL's own schedule): the slots of FULL,
  TAIL, TAIL_H (golden.fixed.taskspace.control_step). The one kept for a row is the one that
  misses the targets least (then the least full + gated).
- The step's models, each with one constant measured on the default build of this robot
  (ControlStep with its default lanes in amaranth.sim):
    full  = max(t_poses + FULL + TAIL, h + TAIL) + c_full     (the poses-time chain, the tail)
    gated >= h + TAIL_H + c_gated                              (TAIL_H waits for h)
  The gated model is a lower bound: with few task-space lanes a gated step's "always"/"post"
  programs or its end-effector tail can finish after h, and the step is longer (measured);
  c_gated is the structural constant only where the default's gated step is bound by h
  (the Panda, the tilted arm: 8; the UR arms' end-effector tail ends after h: 19).
- Gated lower bound for any dataflow lanes within B: per unit u and lanes (f, c) the latency
  with u on (f, c) and every other unit on RICH lanes; a latency <= L then needs at least
  sum_u min{DSP(f, c): that latency <= L}, so within B the dataflow part takes at least
  L_min(B) cycles, and gated >= L_min(B) + min TAIL_H(task-space lanes within the rest) +
  c_gated. (It assumes more lanes never lengthen the pipeline; the script counts the
  exceptions on random lane sets and prints them.)
- --measure B,...: ControlStep(consts, lanes=that row's step lanes, ts_lanes=that row's) in
  amaranth.sim (sim.step.run_spaced; the all-reused pattern of sim.step.cycles_by_update:
  step 1 recomputes every group, step 2 reuses J, M and Lambda) -> measured full, gated.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import random
import sys

import numpy as np

from hw import registry
from hw.datapath import lanes as hl

TOTAL_DSP = 122                     # the whole accelerator (issue 8, the paper's use)
FULL_TARGET, GATED_TARGET = 400, 230
RICH = (8, 4)                       # per dataflow unit: more than any split can give it
TS_MAX = (10, 4)                    # task-space lane sets tried: full <= 10, constant <= 4
TS_UNBOUNDED = (30, 10)             # the task-space tail's floor (no lane limit)


def load(name):
    """A named arm or URDF (golden.robot.load_robot); "tilted": sim.vectors.general_arm_urdf."""
    from golden.robot import load_robot
    if name == "tilted":
        import tempfile
        from sim.vectors import general_arm_urdf
        return load_robot(general_arm_urdf(tempfile.mkdtemp()), ee_frame="panda_hand_tcp")
    return load_robot(name)


def fixed_dsp():
    """DSP48E1 outside both lane sets: the gate's multiplier, the trajectory unit's lanes and
    the end-effector unit's extra lanes of a whole step."""
    from golden.fixed.datapath.formats import dsp_cost
    from golden.fixed.taskspace.gate import DIFF_BITS, FACTOR_BITS
    GATE_DSP = dsp_cost(FACTOR_BITS + 1, DIFF_BITS)     # its one multiplier (unsigned factor)
    return GATE_DSP + trajectory_dsp() + hl.lanes_dsp(hl.STEP_EXTRA_LANES), GATE_DSP


def trajectory_dsp():
    """DSP48E1 of the trajectory unit's lanes (hw.registry)."""
    return hl.lanes_dsp(registry.UNITS["trajectory"].lanes)


def with_extra(lanes):
    """Dataflow lanes -> the lanes of a whole step (STEP_EXTRA_LANES added)."""
    out = dict(lanes)
    for u, (f, c) in hl.STEP_EXTRA_LANES.items():
        out[u] = (out[u][0] + f, out[u][1] + c)
    return out


class Study:
    """One robot's models: the dataflow pipeline (memoised unit schedules), the task-space
    unit's slots per lane set, the searches and the bounds (module docstring)."""

    def __init__(self, robot):
        from golden.fixed.taskspace import control_step as model
        self.robot, self.model = robot, model
        self.units = hl._Units(robot)
        self.spec = model.unit_spec(model.build_program(robot))
        self.ts = {}

    def score(self, lanes):
        """(latency, II, DSP48E1) of dataflow lanes (hw.datapath.lanes' own evaluation)."""
        return hl._evaluate(self.units, lanes)          # (latency, II, DSP)

    def times(self, lanes):
        """(h, t_poses) of the dataflow part on lanes (the pipeline model)."""
        timing = {u: self.units.timing(u, lanes[u]) for u in hl.UNITS}
        trace = {}
        r = hl.pipeline_cycles(self.robot.n, timing, trace=trace)
        return r["latency"], trace["pose"][(0, self.robot.n - 1)]

    def ts_slots(self, lanes):
        """{FULL, TAIL, TAIL_H: slots, dsp} of the task-space unit on lanes (full, constant)."""
        from hw.datapath.schedule import schedule
        if lanes not in self.ts:
            n = schedule(self.spec, sum(lanes), full=lanes[0]).lengths
            m = self.model
            self.ts[lanes] = {"FULL": n[m.FULL], "TAIL": n[m.TAIL], "TAIL_H": n[m.TAIL_H],
                              "dsp": hl.taskspace_dsp(self.spec, lanes)}
        return self.ts[lanes]

    def ts_table(self):
        """ts_slots of every lane set up to TS_MAX."""
        return {(f, c): self.ts_slots((f, c))
                for f in range(1, TS_MAX[0] + 1) for c in range(TS_MAX[1] + 1)}

    def frontier(self):
        """Greedy removal from RICH lanes: one lane set per DSP48E1 count on the way down."""
        cur = {u: RICH for u in hl.UNITS}
        pts = [dict(cur)]
        while True:
            best = None
            for u in hl.UNITS:
                f, c = cur[u]
                for nf, nc in ((f - 1, c), (f, c - 1), (f - 1, c + 1)):
                    if nf < 1 or nc < 0:
                        continue
                    x = {**cur, u: (nf, nc)}
                    s = self.score(x)
                    if s[2] < self.score(cur)[2] and (best is None
                                                       or (s[0], s[2], s[1]) < best[0]):
                        best = ((s[0], s[2], s[1]), x)
            if best is None:
                return pts
            cur = best[1]
            pts.append(dict(cur))

    def best_dataflow(self, budget, frontier):
        """The best dataflow lanes within budget of the three searches (module docstring)."""
        cands = [hl.choose_lanes(self.robot, budget_dsp=budget)]
        inside = [x for x in frontier if hl.lanes_dsp(x) <= budget]
        if inside:
            g = min(inside, key=self.score)
            cands += [g, hl._descend(self.units, g, budget)[1]]
        return min(cands, key=self.score)

    def unit_bounds(self):
        """{(unit, f, c): latency with that unit on (f, c), the others on RICH lanes}."""
        rich = {u: RICH for u in hl.UNITS}
        return {(u, f, c): self.score({**rich, u: (f, c)})[0]
                for u in hl.UNITS for f in range(1, RICH[0] + 1) for c in range(RICH[1] + 1)}

    def least_latency(self, bounds, budget):
        """L_min(budget): the least latency any dataflow lanes within budget can reach (bound)."""
        for L in sorted(set(bounds.values())):
            need = 0
            for u in hl.UNITS:
                ok = [hl.lanes_dsp((f, c)) for (v, f, c), lat in bounds.items()
                      if v == u and lat <= L]
                need += min(ok) if ok else 10 ** 9
            if need <= budget:
                return L
        return None

    def monotonicity_exceptions(self, samples=150, seed=1):
        """Random single-lane additions that lengthen the pipeline -> (exceptions, tried)."""
        rng = random.Random(seed)
        out = []
        for _ in range(samples):
            x = {u: (rng.randint(1, 5), rng.randint(0, 3)) for u in hl.UNITS}
            u = rng.choice(hl.UNITS)
            for df, dc in ((1, 0), (0, 1)):
                y = {**x, u: (x[u][0] + df, x[u][1] + dc)}
                if self.score(y)[0] > self.score(x)[0]:
                    out.append((x, u, (df, dc), self.score(x)[0], self.score(y)[0]))
        return out, 2 * samples


def measure(robot, step_lanes, ts_lanes):
    """(full, gated) cycles of ControlStep in amaranth.sim (module docstring)."""
    import sim.step as st
    from golden.fixed.taskspace import control_step as ts
    from golden.fixed.taskspace.gate import ALL_UPDATED, GROUP_NAMES
    from golden.tsctc import terms
    q = np.stack([robot.q_home, robot.q_home + 0.01])
    dq = np.zeros_like(q)
    try:
        t = terms(robot, q, dq)
    except np.linalg.LinAlgError:               # a singular home pose (the UR5): seed 1
        q0, dq0 = robot.random_states(1, np.random.default_rng(1))
        q, dq = np.concatenate([q0, q0 + 0.01]), np.repeat(dq0, 2, 0)
        t = terms(robot, q, dq)
    base = st.step_words(robot, q, dq, t.p + 0.01, t.R, t.dx, np.zeros((2, 6)), 400.0, 40.0,
                         ts.DEFAULT_DAMPING, gate_on=True, threshold=0.0)[0]
    factors = tuple((0,) * robot.n for _ in GROUP_NAMES)
    words = {**base, "opts": dataclasses.replace(base["opts"], factors=factors)}
    kw = {} if step_lanes is None else {"lanes": step_lanes}
    if ts_lanes is not None:
        kw["ts_lanes"] = ts_lanes
    cyc, upd = st.run_spaced(robot, words, **kw)
    if upd != [ALL_UPDATED, 0]:
        raise AssertionError(f"gate pattern {upd}, not [{ALL_UPDATED}, 0]")
    return cyc[0], cyc[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="tilted", help="a named arm, a URDF, or 'tilted'")
    ap.add_argument("--budgets", default="54,56,58,60,62,64,66,72,78,84,90,98")
    ap.add_argument("--measure", default="", help="budgets to measure in amaranth.sim")
    ap.add_argument("--json", help="write the rows here")
    a = ap.parse_args(argv)
    robot = load(a.robot)
    s = Study(robot)
    rest, _ = fixed_dsp()

    # The default build, measured: the constants of the step's models.
    from hw.taskspace.control_step import DEFAULT_LANES
    default = hl.step_lanes(robot)
    h0, tp0 = s.times(default)
    t0 = s.ts_slots(tuple(DEFAULT_LANES))
    full0, gated0 = measure(robot, None, None)
    c_full = full0 - max(tp0 + t0["FULL"] + t0["TAIL"], h0 + t0["TAIL"])
    c_gated = gated0 - (h0 + t0["TAIL_H"])
    floor = s.ts_slots(TS_UNBOUNDED)
    print(f"{a.robot}: default step lanes {default}, h {h0}, t_poses {tp0}; task space "
          f"{tuple(DEFAULT_LANES)} {t0}; measured full {full0}, gated {gated0} -> c_full "
          f"{c_full}, c_gated {c_gated}; task-space tail floor {TS_UNBOUNDED}: {floor}",
          flush=True)

    table = s.ts_table()
    frontier = s.frontier()
    bounds = s.unit_bounds()
    exc, tried = s.monotonicity_exceptions()
    print(f"monotonicity exceptions: {len(exc)} of {tried} single-lane additions "
          f"{[(e[1], e[2], e[3], e[4]) for e in exc]}", flush=True)
    measure_at = {int(b) for b in a.measure.split(",") if b}
    rows = []
    for B in [int(b) for b in a.budgets.split(",")]:
        df = s.best_dataflow(B, frontier)
        step = with_extra(df)
        h, tp = s.times(step)
        ts_budget = TOTAL_DSP - rest - B
        best = None
        for lanes, sl in table.items():
            if sl["dsp"] > ts_budget:
                continue
            full = max(tp + sl["FULL"] + sl["TAIL"], h + sl["TAIL"]) + c_full
            gated = h + sl["TAIL_H"] + c_gated
            key = (max(full - FULL_TARGET, 0) + max(gated - GATED_TARGET, 0), full + gated)
            if best is None or key < best[0]:
                best = (key, lanes, sl, full, gated)
        L = s.least_latency(bounds, B)
        tails = [sl["TAIL_H"] for sl in table.values() if sl["dsp"] <= ts_budget]
        if ts_budget >= max(sl["dsp"] for sl in table.values()):
            tails.append(floor["TAIL_H"])
        row = {"B": B, "dataflow": {u: list(v) for u, v in df.items()},
               "dataflow_dsp": hl.lanes_dsp(df), "chooser_h": hl.predict(
                   robot, hl.choose_lanes(robot, budget_dsp=B))["latency"],
               "h": h, "t_poses": tp, "ts_budget": ts_budget,
               "gated_bound": (L + min(tails) + c_gated) if L and tails else None}
        if best:
            _, lanes, sl, full, gated = best
            row.update(ts=list(lanes), ts_dsp=sl["dsp"], FULL=sl["FULL"], TAIL=sl["TAIL"],
                       TAIL_H=sl["TAIL_H"], total=hl.lanes_dsp(step) + sl["dsp"] + rest
                       - hl.lanes_dsp(hl.STEP_EXTRA_LANES), full=full, gated=gated)
            if B in measure_at:
                row["measured"] = measure(robot, step, tuple(lanes))
        rows.append(row)
        print(json.dumps(row), flush=True)
    # The gated bound at every split, not only the budgets above.
    ts_min = min(sl["dsp"] for sl in table.values())
    least = hl.lanes_dsp({u: (1, 0) for u in hl.UNITS})
    every = {}
    for B in range(least, TOTAL_DSP - rest - ts_min + 1):
        L = s.least_latency(bounds, B)
        tails = [sl["TAIL_H"] for sl in table.values() if sl["dsp"] <= TOTAL_DSP - rest - B]
        if L is not None and tails:
            every[B] = L + min(tails) + c_gated
    arg = min(every, key=every.get)
    print(f"gated bound over every split B = {least}..{max(every)}: least {every[arg]} "
          f"cycles at B = {arg} (target {GATED_TARGET})", flush=True)
    print("\n| B | dataflow lanes | h | task-space lanes | DSP total | full pred / meas "
          "| gated pred (>=) / meas | gated bound |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "ts" not in r:
            print(f"| {r['B']} | (no task-space lanes fit) |")
            continue
        m = r.get("measured")
        lanes = " ".join(f"{v[0]},{v[1]}" for v in r["dataflow"].values())
        print(f"| {r['B']} | {lanes} | {r['h']} | {r['ts'][0]},{r['ts'][1]} ({r['ts_dsp']}) "
              f"| {r['total']} | {r['full']} / {m[0] if m else '-'} "
              f"| {r['gated']} / {m[1] if m else '-'} | {r['gated_bound']} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"robot": a.robot, "default": {"full": full0, "gated": gated0,
                       "c_full": c_full, "c_gated": c_gated}, "rows": rows,
                       "gated_bound_every_split": every}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
