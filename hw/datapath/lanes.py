"""How the multiply-accumulate lanes of the program units are chosen, per robot: the one place.

    choose_lanes(robot, budget_dsp=BUDGET_DSP) -> {unit: (full, constant)}   dataflow units
    dataflow_lanes(robot, lanes=None)           the lanes hw.dataflow.top.Dataflow builds with
    step_lanes(robot, lanes=None)               the dataflow lanes of a whole step (ControlStep):
                                                the end-effector unit gets STEP_EXTRA_LANES more
    choose_regfiles(robot, lanes)               {unit: "ram" | "ram_by_link"}: each dataflow unit's
                                                register file in the pipelined build
    choose_sincos_units(robot, lanes, regfiles) its sin/cos unit: a bank of iterative
                                                CORDICs, or None (the pipelined one)
    choose_taskspace_lanes(robot, budget_dsp)   the task-space unit's (full, constant) lanes
                                                (a proposal: hw/taskspace/control_step.py does not
                                                use it)

hw.dataflow.top.Dataflow(consts) with lanes=None builds with `choose_lanes(consts.robot)`; an
explicit lanes= dict overrides it unit by unit. The registry's static lanes
(hw.registry.UNITS[...].lanes) are the Panda's hand-tuned reference design (docs/RESULTS.md);
they set the DSP budget (their cost, 60 DSP48E1) and are one of the chooser's starting points.

Cost: a full lane multiplies WORD x WORD, a constant lane WORD x IMM_BITS
(golden.numerics.dsp_cost: 4 and 2 DSP48E1); `lanes_dsp`.

The chooser (pure Python, deterministic, a few seconds per robot, cached per robot):
1. per unit and candidate (full, constant) it schedules that robot's programs (golden.fixed.<unit>
   via the registry) with hw.datapath.engine.DataflowUnit's own rules: each link's issue slots,
   whether the unit overlaps the write-back, and the cycles between back-to-back links;
2. `pipeline_cycles` runs a cycle-level model of the pipelined build's control (sequencer,
   the CORDIC pipeline, each unit's issue / drain / capture / output register, the three FIFOs,
   the fork, the line buffer's reversal, the h collector and the result) on those numbers: the
   latency of one state and the interval between results of a burst, as the RTL counts them
   (tests/test_hw_lanes.py checks it against amaranth.sim of the RTL);
3. a local search over lane counts from two starts (the registry's reference lanes and a
   greedy fill from one full lane per unit) with single-unit moves (add, remove, convert a
   full lane to constant ones and back) and transfers between two units, keeping the budget;
   it minimises (latency, II, DSP48E1) and stops when no move improves that.
4. The search times the units with flip-flop register files; `choose_regfiles` then puts
   each unit's registers in LUT-RAM with one writer lane per register wherever the model
   says no cycle gets later, elsewhere in LUT-RAM with the flip-flop schedule, so the
   build is never slower than the search's figures, and `predict` gives the build's own (a
   RAM file's schedule takes several times longer to make: searching on it would make the
   chooser ~5x slower and, on the five arms measured, chose the same lanes).
"""
from __future__ import annotations

import hashlib
import importlib

from golden.fixed.datapath.formats import IMM_BITS, WORD
from golden.numerics import dsp_cost
from hw.datapath import fields
from hw.datapath.engine import BY_LINK, DataflowUnit, choose_regfile
from hw import registry

UNITS = registry.names("dataflow")          # pose velocity acceleration force torque end_eff.
REFERENCE_LANES = registry.reference_lanes("dataflow")
FULL_DSP = dsp_cost(WORD, WORD)             # a full lane: register x register
CONST_DSP = dsp_cost(WORD, IMM_BITS)        # a constant lane: register x immediate


def lanes_dsp(lanes, full_dsp=FULL_DSP, const_dsp=CONST_DSP) -> int:
    """DSP48E1 of {unit: (full, constant)} (or of one (full, constant) pair)."""
    if isinstance(lanes, tuple):
        lanes = {"_": lanes}
    return sum(f * full_dsp + c * const_dsp for f, c in lanes.values())


BUDGET_DSP = lanes_dsp(REFERENCE_LANES)     # the dataflow part's budget (60 DSP48E1)
BURST = 3                                   # states the model runs back to back for the II


def robot_key(robot) -> str:
    """A fingerprint of every robot constant the programs are built from (the cache key)."""
    h = hashlib.sha256(repr((robot.joint_names, robot.ee_frame)).encode())
    for a in (robot.axis, robot.R_parent, robot.p_parent, robot.mass, robot.com, robot.inertia,
              robot.q_min, robot.q_max, robot.dq_max, robot.R_ee, robot.p_ee, robot.gravity):
        h.update(a.tobytes())
    return h.hexdigest()[:16]


# ---- per unit: its programs scheduled on candidate lanes -----------------------------------

class _Units:
    """One robot's dataflow units: spec per unit (built once) and, per (unit, lanes), the
    scheduled unit's numbers, memoised."""

    def __init__(self, robot):
        self.robot = robot
        self.specs = {u: importlib.import_module(registry.UNITS[u].model).unit(robot)
                      for u in UNITS}
        self.memo = {}
        self.scores = {}

    def timing(self, unit, lanes, regfile="ff"):
        """(lengths by link, cycles_per_link by link, overlap) of `unit` on lanes (full, const)
        with register file `regfile` ("ff", BY_LINK (the same schedule) or "ram": the
        search's is "ff", the build's choose_regfiles'; module docstring), from
        hw.datapath.engine.DataflowUnit (the RTL's own scheduling and overlap decision)."""
        key = (unit, tuple(lanes), regfile)
        if key not in self.memo:
            spec = self.specs[unit]
            u = DataflowUnit(spec, self.robot.n, *fields.unit_fields(self.robot, unit),
                             lanes=tuple(lanes), overlap=True, regfile=regfile)
            u._MustUse__silence = True          # built for its schedule only
            order = list(spec.link_order)
            length = {link: u.sched.lengths[k] for k, link in enumerate(order)}
            cpl = {link: u.cycles_per_link[k] for k, link in enumerate(order)}
            self.memo[key] = (length, cpl, u.overlap)
        return self.memo[key]

    def auto_regfile(self, unit, lanes):
        """The register file `unit` on lanes chooses by itself (regfile "auto")."""
        full, const = lanes
        return choose_regfile(self.specs[unit], True, lanes=full + const, full=full)

    def has_constant_work(self, unit):
        """Whether a constant lane can take anything: a statement without a register x
        register product (hw.datapath.schedule puts only those on constant lanes)."""
        return any(s.op == "mac" and not any(t.kind in ("vv", "vr") for t in s.terms)
                   for p in self.specs[unit].programs for s in p.stmts)


# ---- the pipeline model ----------------------------------------------------------------------

class _Engine:
    """hw.datapath.engine.DataflowUnit's control: issue `length` slots, drain LAT_SLOTS, capture into
    the output register; with overlap the next item is accepted while this one drains."""

    def __init__(self, length, overlap):
        from hw.datapath.schedule import LAT_SLOTS
        self.length, self.overlap, self.lat = length, overlap, LAT_SLOTS
        self.run = self.count = self.drain = 0
        self.pending = False
        self.item = self.d_item = self.out = None       # out: item in the output register

    def ready(self, in_item, o_ready):
        out_free = self.out is None or o_ready
        can_capture = self.pending and out_free
        idle = not self.run and self.drain == 0 and not self.pending
        ok = idle or (not self.run and can_capture)
        if self.overlap and not ok and in_item is not None:
            ok = (not self.run and self.drain != 0 and out_free
                  and self.length[in_item[1]] > self.drain)
        return ok, can_capture

    def step(self, in_item, accept, o_ready, can_capture):
        """One clock edge (the order of hw.datapath.engine's sync assignments)."""
        if o_ready:
            self.out = None
        run, count, drain = self.run, self.count, self.drain
        captured = self.d_item if self.overlap else self.item    # the values before the edge
        if run:
            self.count = count - 1
            if count == 1:
                self.run, self.drain = 0, self.lat
                self.d_item = self.item
        if drain:
            self.drain = drain - 1
            if drain == 1:
                self.pending = True
        if can_capture:
            self.out = captured
            self.pending = False
        if accept:
            self.item = in_item
            length = self.length[in_item[1]]
            self.count = length - 1
            if length > 1:
                self.run = 1
            else:
                self.run, self.drain = 0, self.lat
                self.d_item = in_item


class _Cordic:
    """hw.datapath.sincos.SinCosUnit: `stages` stages that advance together when the last is
    empty or taken; out is the last stage's item."""

    def __init__(self, stages):
        self.stages = [None] * stages

    @property
    def out(self):
        return self.stages[-1]

    def i_ready(self, o_ready):
        return self.out is None or o_ready

    def step(self, item, taken):
        if self.out is None or taken:
            self.stages = [item] + self.stages[:-1]


class _Bank:
    """hw.datapath.sincos.SinCosBank: `units` iterative units taking angles in turn, each
    holding its angle `stages` cycles from acceptance to a result, then until it is taken."""

    def __init__(self, units, stages):
        self.stages = stages
        self.item, self.left = [None] * units, [0] * units
        self.put = self.get = 0

    @property
    def out(self):
        g = self.get
        return self.item[g] if self.item[g] is not None and self.left[g] == 0 else None

    def i_ready(self, o_ready):
        p = self.put
        running = self.item[p] is not None and self.left[p] > 0
        done = self.item[p] is not None and self.left[p] == 0
        return not running and (not done or (o_ready and self.get == p))

    def step(self, item, taken):
        units = len(self.item)
        if taken:
            self.item[self.get] = None
            self.get = (self.get + 1) % units
        self.left = [max(0, x - 1) for x in self.left]
        if item is not None:
            self.item[self.put], self.left[self.put] = item, self.stages - 1
            self.put = (self.put + 1) % units


class _Fifo:
    def __init__(self, depth):
        self.depth, self.q = depth, []

    @property
    def head(self):
        return self.q[0] if self.q else None

    @property
    def w_rdy(self):
        return len(self.q) < self.depth


class _LineBuffer:
    """hw/dataflow/line_buffer.py's control: two banks of n items, written 0 .. n-1 and read
    n-1 .. 0 (an address, a read and a presenting cycle per item); the last link is passed
    straight through when its bank is the one to read next."""

    def __init__(self, n):
        self.n = n
        self.mem = [{}, {}]
        self.full = [False, False]      # bank b holds a whole step
        self.w, self.r = 0, 0           # the banks written and read
        self.state, self.k, self.out = "IDLE", 0, None      # the read side: link k, presented

    @property
    def i_ready(self):
        return not self.full[self.w]

    def step(self, item, o_ready):
        """One clock edge: `item` written (or None), the presented item taken if o_ready."""
        n = self.n
        set_full, clr_full = [False, False], [False, False]
        last_in = item is not None and item[1] == n - 1
        if item is not None:
            self.mem[self.w][item[1]] = item
        w_now = self.w
        if last_in:
            set_full[self.w] = True
            self.w ^= 1
        if self.state == "IDLE":
            if self.full[self.r]:
                self.k, self.state = n - 1, "ADDRESS"
            elif last_in and self.r == w_now:
                self.k, self.out, self.state = n - 1, item, "PRESENT"
        elif self.state == "ADDRESS":
            self.state = "READ"
        elif self.state == "READ":
            self.out, self.state = self.mem[self.r][self.k], "PRESENT"
        elif o_ready:                           # PRESENT, taken
            self.out = None
            if self.k == 0:
                clr_full[self.r] = True
                self.r ^= 1
                self.state = "IDLE"
            else:
                self.k, self.state = self.k - 1, "ADDRESS"
        self.full = [(self.full[b] or set_full[b]) and not clr_full[b] for b in (0, 1)]


def pipeline_cycles(n, timing, states=1, limit=100000, trace=None, sincos_units=None) -> dict:
    """Cycle-level model of the pipelined dataflow build's control (hw/dataflow/top.py with data
    reuse and depth-2 FIFOs) for `states` states offered back to back: {"latency": cycles from
    the first state's acceptance to its result (what the RTL's counter says), "results": the
    cycle of each result counted from the first acceptance, "ii": the largest interval between
    consecutive results (None for one state)}. timing: {unit: (lengths by link,
    cycles_per_link by link, overlap)} (_Units.timing); sincos_units: None for the pipelined
    CORDIC, else the units of a hw.datapath.sincos.SinCosBank. Items are (state, link)."""
    from hw.datapath.sincos import STAGES
    cordic = _Cordic(STAGES) if sincos_units is None else _Bank(sincos_units, STAGES)
    eng = {u: _Engine(timing[u][0], timing[u][2]) for u in UNITS}
    pos, vel, acc = eng["pose"], eng["velocity"], eng["acceleration"]
    frc, trq, ee = eng["force"], eng["torque"], eng["end_effector"]
    f1, f2, f3, fe, ts = _Fifo(2), _Fifo(2), _Fifo(2), _Fifo(2), _Fifo(4)
    have, link, state = False, 0, 0     # sequencer
    done_a = done_b = False             # fork
    lb = _LineBuffer(n)
    h_done = False
    accepted, results = [], []
    for now in range(limit):
        # Combinational signals from the registered state, downstream first.
        h_done_before = h_done
        last_now = trq.out is not None and not h_done and trq.out[1] == 0
        res_valid = fe.head is not None and ts.head is not None and (h_done or last_now)
        t_in = lb.out
        t_ready, t_cap = trq.ready(t_in, not h_done)
        lb_i_ready = lb.i_ready
        f_in = f3.head
        f_ready, f_cap = frc.ready(f_in, lb_i_ready)
        lb_in = frc.out if lb_i_ready else None
        need_b = acc.out is not None and acc.out[1] == n - 1
        e_in = acc.out if need_b and not done_b else None
        e_ready, e_cap = ee.ready(e_in, fe.w_rdy)
        a_valid = acc.out is not None and not done_a
        a_o_ready = (done_a or f3.w_rdy) and (not need_b or done_b or e_ready)
        a_in = f2.head
        a_ready, a_cap = acc.ready(a_in, a_o_ready)
        v_in = f1.head
        v_ready, v_cap = vel.ready(v_in, f2.w_rdy)
        p_in = cordic.out
        p_ready, p_cap = pos.ready(p_in, f1.w_rdy)
        advance = cordic.i_ready(p_ready)
        forward = not have and ts.w_rdy and len(accepted) < states
        link_valid = have or forward
        link_item = (len(accepted), 0) if forward else (state, link)
        # Clock edge.
        if res_valid:
            results.append(now)
            if len(results) == states:
                break
        acc_out = acc.out
        if trace is not None:
            t0 = accepted[0] if accepted else now
            for name, item, taken in (("sincos", p_in, p_in is not None and p_ready),
                                      ("pose", pos.out, f1.w_rdy), ("velocity", vel.out, f2.w_rdy),
                                      ("acceleration", acc_out, a_o_ready),
                                      ("force", frc.out, lb_i_ready),
                                      ("line_buffer", lb.out, t_ready),
                                      ("torque", trq.out, not h_done),
                                      ("end_effector", ee.out, fe.w_rdy)):
                if item is not None and taken:
                    trace.setdefault(name, {}).setdefault(item, now - t0)
        if acc_out is not None:                 # the fork
            if a_o_ready:
                done_a = done_b = False
            else:
                done_a = done_a or (a_valid and f3.w_rdy)
                done_b = done_b or (e_in is not None and e_ready)
        writes = ((f1, pos.out if f1.w_rdy else None, v_in is not None and v_ready),
                  (f2, vel.out if f2.w_rdy else None, a_in is not None and a_ready),
                  (f3, acc_out if a_valid and f3.w_rdy else None, f_in is not None and f_ready),
                  (fe, ee.out if fe.w_rdy else None, res_valid),
                  (ts, now if forward else None, res_valid))
        if trq.out is not None and not h_done and trq.out[1] == 0:      # h collector
            h_done = True
        if res_valid:
            h_done = False
        lb.step(lb_in, t_ready)
        for e, i, r, o, c in ((pos, p_in, p_ready, f1.w_rdy, p_cap),
                              (vel, v_in, v_ready, f2.w_rdy, v_cap),
                              (acc, a_in, a_ready, a_o_ready, a_cap),
                              (frc, f_in, f_ready, lb_i_ready, f_cap),
                              (trq, t_in, t_ready, not h_done_before, t_cap),
                              (ee, e_in, e_ready, fe.w_rdy, e_cap)):
            e.step(i, i is not None and r, o, c)
        for q, w, r in writes:
            if r:
                q.q.pop(0)
            if w is not None:
                q.q.append(w)
        # sequencer and CORDIC
        cordic.step(link_item if link_valid and advance else None,
                    p_in is not None and p_ready)
        if forward:
            accepted.append(now)
            have, link, state = True, 0, len(accepted) - 1
        if link_valid and advance:
            if link_item[1] == n - 1:
                link, have = 0, False
            else:
                link = link_item[1] + 1
    else:
        raise RuntimeError(f"pipeline model: no result in {limit} cycles")
    lat = results[0] - accepted[0]
    gaps = [b - a for a, b in zip(results, results[1:])]
    return {"latency": lat, "results": [r - accepted[0] for r in results],
            "ii": max(gaps) if gaps else None}


# ---- the search ------------------------------------------------------------------------------

def _evaluate(units, lanes, regfiles=None) -> tuple:
    """(latency, II, DSP48E1) of the pipelined build with `lanes` and the units' register
    files `regfiles` ({unit: "ff" | "ram" | BY_LINK}; None: all "ff") (the pipeline model on
    a burst of three states: the first result is the latency of a state alone, since the
    later states only ever queue behind it), memoised."""
    return _times(units, lanes, regfiles)[:2] + (lanes_dsp(lanes),)


def _times(units, lanes, regfiles=None, sincos_units=None) -> tuple:
    """(latency, II, poses, ee) of the pipelined build (see _evaluate; sincos_units: as
    pipeline_cycles): poses and ee are the cycles the first state's last link pose and its
    end-effector words leave their units, which a whole step starts its task-space programs
    on (hw.taskspace.control_step)."""
    files = regfiles or dict.fromkeys(UNITS, "ff")
    key = (tuple(lanes[u] for u in UNITS), tuple(files[u] for u in UNITS), sincos_units)
    if key not in units.scores:
        timing = {u: units.timing(u, lanes[u], files[u]) for u in UNITS}
        trace = {}
        burst = pipeline_cycles(units.robot.n, timing, states=BURST, trace=trace,
                                sincos_units=sincos_units)
        last = (0, units.robot.n - 1)
        units.scores[key] = (burst["latency"], burst["ii"], trace["pose"][last],
                             trace["end_effector"][last])
    return units.scores[key]


def _moves(units, lanes, budget):
    """Neighbours of `lanes` within the budget, in a fixed order: one unit gains, loses or
    converts lanes (a full lane for two constant ones and back), or one unit's lane moves to
    another unit."""
    const_ok = {u: units.has_constant_work(u) for u in UNITS}

    def changed(base, u, df, dc):
        f, c = base[u]
        f, c = f + df, c + dc
        if f < 1 or c < 0 or (dc > 0 and not const_ok[u]):
            return None
        return {**base, u: (f, c)}

    singles = ((1, 0), (0, 1), (-1, 0), (0, -1), (-1, 2), (1, -2))
    out = []
    for u in UNITS:
        for df, dc in singles:
            new = changed(lanes, u, df, dc)
            if new is not None:
                out.append(new)
    for u in UNITS:
        for lose in ((-1, 0), (0, -1)):
            base = changed(lanes, u, *lose)
            if base is None:
                continue
            for v in UNITS:
                if v == u:
                    continue
                for gain in ((1, 0), (0, 1), (0, 2)):
                    new = changed(base, v, *gain)
                    if new is not None:
                        out.append(new)
    return [x for x in out if lanes_dsp(x) <= budget]


def _descend(units, lanes, budget):
    """Best-improvement local search from `lanes`: (key, lanes) of the local optimum, key =
    (latency, II, DSP48E1, lanes in unit order) (the last makes ties deterministic)."""
    def key(x):
        return _evaluate(units, x) + (tuple(x[u] for u in UNITS),)
    best = (key(lanes), lanes)
    while True:
        cand = min(((key(x), x) for x in _moves(units, best[1], budget)), key=lambda kx: kx[0])
        if cand[0] >= best[0]:
            return best
        best = cand


_CHOSEN = {}


def choose_lanes(robot, budget_dsp: int = BUDGET_DSP) -> dict:
    """{unit: (full, constant)} of the dataflow units for `robot`: the least latency of the
    pipelined build within budget_dsp DSP48E1 (then the least II, then the fewest DSP48E1);
    module docstring: how. Deterministic; cached per robot (robot_key) and budget."""
    ck = (robot_key(robot), budget_dsp)
    if ck not in _CHOSEN:
        units = _Units(robot)
        least = {u: (1, 0) for u in UNITS}
        if lanes_dsp(least) > budget_dsp:
            raise ValueError(f"{budget_dsp} DSP48E1 cannot hold one full lane per dataflow unit "
                             f"({lanes_dsp(least)})")
        starts = [least] + ([dict(REFERENCE_LANES)]
                            if lanes_dsp(REFERENCE_LANES) <= budget_dsp else [])
        _CHOSEN[ck] = dict(min((_descend(units, s, budget_dsp) for s in starts),
                               key=lambda kx: kx[0])[1])
    return dict(_CHOSEN[ck])


def dataflow_lanes(robot, lanes=None) -> dict:
    """The lanes hw.dataflow.top.Dataflow(consts, lanes) builds with: choose_lanes(robot), then
    any unit given in `lanes` as given."""
    return {**choose_lanes(robot), **(lanes or {})}


# The whole step's split tail (golden.fixed.taskspace.control_step.TAIL_EE) starts on the
# end-effector words dx, dJdq: with the dataflow part's own choice they come ~7 cycles before h
# (the end-effector unit is off the dataflow's critical path, so the chooser gives it one lane).
# A ControlStep gives that unit this many lanes more, so they come ~40 cycles before h.
STEP_EXTRA_LANES = {"end_effector": (0, 1)}


def step_lanes(robot, lanes=None) -> dict:
    """The dataflow lanes hw.taskspace.control_step.ControlStep builds with: choose_lanes(robot)
    plus STEP_EXTRA_LANES, then any unit given in `lanes` as given."""
    chosen = choose_lanes(robot)
    for unit, (full, const) in STEP_EXTRA_LANES.items():
        chosen[unit] = (chosen[unit][0] + full, chosen[unit][1] + const)
    return {**chosen, **(lanes or {})}


_FILES = {}
_UNITS = {}


def _units_of(robot) -> _Units:
    """One _Units per robot (robot_key) for the choices after the lane search, so their
    schedules and model runs are made once per process."""
    key = robot_key(robot)
    if key not in _UNITS:
        _UNITS[key] = _Units(robot)
    return _UNITS[key]


def choose_regfiles(robot, lanes) -> dict:
    """{unit: "ram" | BY_LINK}: the register file of each dataflow unit of the pipelined
    build with `lanes` (every unit's), both LUT-RAM banks. Each unit starts with its own
    choice (regfile "auto", hw.datapath.engine.choose_regfile: "ram", one writer lane per
    register, where no link's program gets longer, else BY_LINK, the flip-flop file's
    schedule); then, in unit order, a unit on BY_LINK moves to "ram" if the pipeline model
    says that none of the latency, the II, the cycle the last link pose leaves and the cycle
    the end-effector words leave gets later than with the flip-flop schedule everywhere (so
    neither the dataflow part nor a whole step gets slower). "ram" is the smaller file (a
    register in one bank), BY_LINK smaller than flip-flops (whose operand multiplexers span
    every register: 22-44 % fewer LUTs per dataflow unit, docs/RESULTS.md). Deterministic;
    cached per robot and lanes."""
    ck = (robot_key(robot), tuple(tuple(lanes[u]) for u in UNITS))
    if ck not in _FILES:
        units = _units_of(robot)
        files = {u: units.auto_regfile(u, lanes[u]) for u in UNITS}
        bound = _times(units, lanes)
        for u in UNITS:
            if files[u] != "ram":
                trial = {**files, u: "ram"}
                if all(a <= b for a, b in zip(_times(units, lanes, trial), bound)):
                    files = trial
        _FILES[ck] = files
    return dict(_FILES[ck])


# A bank of this many iterative CORDICs at most replaces the pipelined one: three take 4,101
# LUT and 457 FF against its 5,109 and 2,241 (yosys synth_xilinx, docs/RESULTS.md); four
# would take more LUTs than it.
MAX_SINCOS_UNITS = 3


def choose_sincos_units(robot, lanes, regfiles) -> int | None:
    """The sin/cos unit of the pipelined dataflow build with `lanes` and `regfiles`: the
    fewest units of a hw.datapath.sincos.SinCosBank (up to MAX_SINCOS_UNITS) with which the
    pipeline model says none of the latency, the II, the cycle the last link pose leaves and
    the cycle the end-effector words leave gets later than with the pipelined SinCosUnit, or
    None (the pipelined unit) if no bank that small keeps them."""
    units = _units_of(robot)
    bound = _times(units, lanes, regfiles)
    for count in range(1, MAX_SINCOS_UNITS + 1):
        if all(a <= b for a, b in zip(_times(units, lanes, regfiles, count), bound)):
            return count
    return None


def predict(robot, lanes=None) -> dict:
    """The pipeline model's numbers for `robot` built with dataflow_lanes(robot, lanes), the
    register files choose_regfiles and the sin/cos unit choose_sincos_units give it:
    {"lanes", "regfiles", "sincos_units", "latency", "ii", "dsp"}."""
    used = dataflow_lanes(robot, lanes)
    units = _units_of(robot)
    files = choose_regfiles(robot, used)
    bank = choose_sincos_units(robot, used, files)
    lat, ii = _times(units, used, files, bank)[:2]
    return {"lanes": used, "regfiles": files, "sincos_units": bank, "latency": lat, "ii": ii,
            "dsp": lanes_dsp(used)}


# ---- the task-space unit (a proposal: hw/taskspace/control_step.py keeps registry's lanes) -------

def taskspace_dsp(spec, lanes) -> int:
    """DSP48E1 of the task-space unit with `lanes` (full, constant) on `spec`
    (golden.fixed.taskspace.control_step.unit_spec): its lanes are as wide as its widest format,
    plus one reciprocal lane per reciprocal operand format (golden.numerics.reciprocal_dsp)."""
    from golden.numerics import reciprocal_dsp
    from hw.datapath.schedule import formats_of
    width = max(f.width for f in formats_of(spec).values())
    recips = {s.src_fmt for p in spec.programs for s in p.stmts if s.op == "recip"}
    return (lanes_dsp(lanes, dsp_cost(width, width), dsp_cost(width, IMM_BITS))
            + len(recips) * reciprocal_dsp())


def choose_taskspace_lanes(robot, budget_dsp: int | None = None) -> dict:
    """(full, constant) lanes of the task-space unit for `robot` that give the shortest step
    part it owns, program 0 plus the longest law tail (hw.datapath.schedule slots; one item at a
    time, no overlap), within budget_dsp (default: the registry's task-space lanes' cost for this
    robot). Only lane sets that fill the budget are tried (more lanes never lengthen these programs
    much), one per full-lane count, ~1.5 s of scheduling each. -> {"lanes", "dsp", "slots": (program
    0, longest tail), "reference": the same for the registry's lanes, "tried": {lanes: slots}}."""
    from golden.fixed.taskspace import control_step as model
    from hw.datapath.schedule import schedule
    spec = model.unit_spec(model.build_program(robot))
    ref = registry.UNITS["taskspace"].lanes
    budget = taskspace_dsp(spec, ref) if budget_dsp is None else budget_dsp
    full_dsp = taskspace_dsp(spec, (1, 0)) - taskspace_dsp(spec, (0, 0))
    const_dsp = taskspace_dsp(spec, (0, 1)) - taskspace_dsp(spec, (0, 0))

    def slots(lanes):
        n = schedule(spec, sum(lanes), full=lanes[0]).lengths
        return n[0], max(n[1:])
    tried = {}
    f = 1
    while taskspace_dsp(spec, (f, 0)) <= budget:
        c = (budget - taskspace_dsp(spec, (f, 0))) // const_dsp
        tried[(f, c)] = slots((f, c))
        f += 1
    if not tried:
        raise ValueError(f"{budget} DSP48E1 cannot hold the task-space unit's one full lane "
                         f"and reciprocal lanes ({taskspace_dsp(spec, (1, 0))})")
    best = min(tried, key=lambda x: (sum(tried[x]), taskspace_dsp(spec, x), x))
    ref_slots = tried.get(ref) or slots(ref)
    return {"lanes": best, "dsp": taskspace_dsp(spec, best), "slots": tried[best],
            "reference": {"lanes": ref, "dsp": taskspace_dsp(spec, ref), "slots": ref_slots},
            "budget": budget, "full_dsp": full_dsp, "tried": tried}
