"""Scheduler of the program units: statements -> microcode per lane and slot (pure Python).

`schedule(spec, lanes, ...)` list-schedules each program of a unit (golden.fixed.datapath.program.
UnitSpec) onto its lanes and returns a `Schedule`: the registers, one `Instr` per lane and
slot, the programs' lengths. hw/datapath/engine.py turns it into ROMs and a datapath; nothing here
touches Amaranth, so the scheduler's rules (hazards, register banks, lane fit, register
lifetimes) are tested in plain Python (tests/test_schedule.py).

Timing the rules rely on (hw/datapath/engine.py, hw/datapath/mac.py, hw/datapath/reciprocal.py): the
microcode of slot t is read from the ROMs in cycle t and its operands fetched in cycle t + 1; a MAC
lane's result is written in cycle f + READ_SLOTS + 1 for a statement whose last term is in slot f, a
reciprocal lane's in cycle f + RECIP_READ_SLOTS + 1; the operand fetch takes a result being written
in the same cycle straight from the lane (bypass).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from golden.fixed.datapath.formats import WORD
from hw.datapath.mac import LATENCY as MAC_LATENCY, SHIFT_BITS, SHL_BITS
from hw.datapath.reciprocal import LATENCY as RECIP_LATENCY

LAT_SLOTS = MAC_LATENCY + 1       # ROM read (1) + lane latency: slots from last term to readable
READ_SLOTS = LAT_SLOTS - 1        # ... by a later statement's operand fetch, which takes the lane
                                  # result straight off the write-back (bypass)
RECIP_READ_SLOTS = RECIP_LATENCY  # the same for a reciprocal lane's result
B_REG, B_IMM, B_ONE = 0, 1, 2     # Instr.b_mode: b is a register, the immediate, or 1


@dataclass(frozen=True)
class Instr:
    """One microcode word of one lane and slot (a term of a statement, or a reciprocal).
    MAC lanes: a (register or, a_imm, the immediate), b (register, immediate or 1 by b_mode;
    recip: b is a reciprocal register), neg, shl, first / last term of the statement, the
    rounding shift, the saturation width index sat, the destination register. Reciprocal
    lanes use valid, a and dst only."""
    valid: int = 1
    a: int = 0
    a_imm: int = 0
    b: int = 0
    b_mode: int = B_REG
    imm: int = 0
    neg: int = 0
    shl: int = 0
    first: int = 0
    last: int = 0
    shift: int = 0
    sat: int = 0
    recip: int = 0
    dst: int = 0


IDLE = Instr(valid=0)


@dataclass
class Schedule:
    """Result of `schedule`: registers, microcode per program / lane / slot, lengths."""
    registers: list          # register names, index = address ("x@0", "x@1": banks of a source)
    slots: list              # per program: list over lanes of list (per slot) of Instr | None
    lengths: list            # per program: issue slots
    acc_width: int
    banked: set              # carried-state sources, one register per bank
    width: int = WORD        # register and lane width (the widest format)
    sat_widths: tuple = (WORD,)     # saturation widths, index = Instr.sat
    recip_formats: tuple = ()       # source format of each reciprocal lane
    reg_widths: dict = None         # register -> bits of its format
    finish: list = None             # per program: statement dst -> slot of its last term
    lanes_of: list = None           # per program: statement dst -> its lane
    writers: dict = None            # register index -> lanes whose results write it (sorted)
    shift_ranges: dict = None       # MAC lane -> (largest shl, smallest, largest shift) its
                                    # ops reach, reciprocal products' exponents included

    def writer_lane(self, reg: int) -> int | None:
        """The one lane writing register `reg` (None: written only at accept, an input).
        Raises if several lanes write it (a schedule made without single_writer)."""
        lanes = self.writers.get(reg, ())
        if len(lanes) > 1:
            raise ValueError(f"register {self.registers[reg]} has writers {lanes}")
        return lanes[0] if lanes else None


def formats_of(spec) -> dict:
    """{register: QFormat} of a unit: inputs, carried state and every statement's result."""
    fmt = dict(spec.inputs)
    fmt.update(getattr(spec, "carry_fmt", {}) or {})
    for prog in spec.programs:
        for s in prog.stmts:
            fmt[s.dst] = s.fmt
    return fmt


def _acc_width(programs, width=WORD):
    base = 2 * width - 2
    acc = 2 * width
    for prog in programs:
        for s in prog.stmts:
            nbits = max(1, len(s.terms)).bit_length()
            acc = max(acc, base + max(t.shl for t in s.terms) + nbits + 2,
                      s.shift + 2)      # the rounding half 2^(shift-1) starts the sum
    return acc


_PRIORITIES = (lambda start, chain, terms, k: (start, -chain, k),
               lambda start, chain, terms, k: (start, -terms, -chain, k),
               lambda start, chain, terms, k: (start - chain, start, k),
               lambda start, chain, terms, k: (-chain, start, k),
               lambda start, chain, terms, k: (start - 2 * chain, start, k))


def schedule(spec, lanes: int, overlap: bool = False, full: int | None = None,
             allocate: bool = False, single_writer: bool = False,
             lane_priority=None, read_ports: int | None = None,
             lane_affinity: bool = True, _lane_hint: dict | None = None) -> Schedule:
    """List-schedule each link's statements onto `lanes` lanes (one term per lane per slot).

    Lanes 0 .. full-1 multiply register by register; the others (constant lanes) only register
    by constant, so a statement with a register product goes on a full lane. A reciprocal
    statement goes on the reciprocal lane built for its operand's format (one lane per format,
    numbered after the MAC lanes); its result is readable RECIP_READ_SLOTS after its slot.

    A statement's terms occupy consecutive slots of one lane; it may start once every register
    it reads is on the write-back (READ_SLOTS after its producer's last term). Among ready
    statements the one that can start earliest goes first, ties broken by the longest chain
    behind it (and other priorities: the shortest schedule is kept).

    Carried state has no registers of its own: a source (e.g. the link's R, read by the next
    link as R_prev) has two banks, program k writes bank k % 2 and reads the previous link's
    value from the other bank, so nothing is copied between items and no write of one link can
    hit a value the other still reads. overlap: the next item is accepted as soon as this one
    has issued its last slot, so a term of program k reading carried x issues no earlier than
    finish_{k-1}(source of x) + READ_SLOTS - length_{k-1} (its operand fetch then meets the
    previous item's write-back, bypassed). The order of a statement's terms does not change
    its exact sum, so the terms are issued in the order their operands become ready.

    allocate (units without carried state): intermediate results share physical registers
    by lifetime (`_allocate`); inputs and outputs keep registers of their own.

    single_writer: every register is written by one lane only, in every program (what a
    register file in RAM needs: one bank per lane, each with its lane's write port). A
    statement whose result register another program also writes goes on that register's
    lane: the lane one program gives it when scheduled alone, the first program in
    `lane_priority` (program indices) that writes it choosing, or, without lane_priority, the
    best (shortest in all) of: each program leading in turn (then the longest first), or the
    first program to place it choosing among the lanes every writer fits. Allocated
    intermediates share registers only with results of the same lane.

    read_ports (with single_writer; None: no limit): the distinct registers one lane's bank
    may be read at in one slot. The RAM register file gives every operand port that reads a
    bank a copy of it (hw/datapath/regfile.py), written in the same pass: the paper's separate
    J^T copy, for every bank. The ablation: read_ports=3 is one LUT-RAM per bank and no copy
    (a RAM32M has three read addresses beside its write address), 2 a dual-ported memory; a
    term whose reads would exceed the limit waits, and a term that multiplies two registers
    of one bank needs read_ports >= 2 (ValueError).

    lane_affinity (with single_writer, the RAM register file's schedule): each program is
    also placed preferring, among the lanes where a statement can start first, the one that
    already reads most of its inputs (in this program or an earlier one), and that placement
    is kept wherever no other is shorter: the operand ports' multiplexers over the input
    flip-flops then span fewer inputs (docs/RESULTS.md)."""
    if single_writer and lanes == 1:    # one MAC lane (reciprocals have their own): holds
        single_writer = False
    if single_writer and _lane_hint is None:
        return _best_single_writer(spec, lanes, overlap, full, allocate, lane_priority,
                                   read_ports, lane_affinity)
    return _Scheduler(spec, lanes, overlap, full, allocate, single_writer, read_ports,
                      _lane_hint, lane_affinity).run()


def _best_single_writer(spec, lanes, overlap, full, allocate, lane_priority, read_ports,
                        lane_affinity):
    """single_writer without a lane hint: the shortest (in all) of the schedules made with
    each hint `_lane_hint_of` derives from the unconstrained schedule (schedule's docstring)."""
    free = schedule(spec, lanes, overlap, full, allocate)
    by_length = sorted(range(len(free.lengths)), key=lambda k: -free.lengths[k])
    orders = ([list(lane_priority)] if lane_priority is not None else
              [[lead] + by_length for lead in by_length])
    hints = [{}] if lane_priority is None else []
    for order in orders:
        for relabel in (False, True):
            hints.append(_lane_hint_of(free, order, lanes, full, relabel))
    return min((schedule(spec, lanes, overlap, full, allocate, True, None, read_ports,
                         lane_affinity, h)
                for h in hints), key=lambda sch: sum(sch.lengths))


@dataclass
class _Program:
    """One program as the list scheduler sees it: its statements, each statement's producer
    index by dst, the lanes it may take, its result's read latency, the statements it waits
    for, the longest chain behind it, and the earliest slot of each carried symbol (overlap)."""
    kp: int
    stmts: list
    prod: dict
    fits: list
    read: list
    deps: list
    chain: list
    floor: dict


@dataclass
class _Placement:
    """What the list scheduler made of one program: its length, the microcode per lane, each
    statement's last slot and its lane."""
    length: int
    lane_slots: list
    finish: dict
    placed: dict


class _Scheduler:
    """One schedule() call with a fixed lane hint (or none needed): the unit's registers and
    lane rules (__init__), then each program in turn (run). Holds only what every program
    shares: the register names and addresses, the formats, the lanes each register is bound
    to (single_writer)."""

    def __init__(self, spec, lanes, overlap, full, allocate, single_writer, read_ports,
                 lane_hint, lane_affinity=True):
        if read_ports is not None and (not single_writer or read_ports < 1):
            raise ValueError(f"{spec.name}: read_ports={read_ports} needs single_writer and >= 1")
        full = lanes if full is None else full
        if not 1 <= full <= lanes:
            raise ValueError(f"{spec.name}: {full} full lanes of {lanes}")
        self.spec, self.lanes, self.full, self.overlap = spec, lanes, full, overlap
        self.single_writer, self.read_ports = single_writer, read_ports
        self.carried = dict(spec.carry)
        self.banked = set(self.carried.values())
        self.fmt = formats_of(spec)
        self.width = max(f.width for f in self.fmt.values())
        stmts = [st for p in spec.programs for st in p.stmts]
        self.sat_widths = tuple(sorted({st.fmt.width for st in stmts if st.op == "mac"}
                                       or {self.width}))
        self.recip_formats = tuple(sorted({st.src_fmt for st in stmts if st.op == "recip"},
                                          key=lambda f: (f.width, f.frac)))
        self.recip_src = {st.dst: st.src_fmt for st in stmts if st.op == "recip"}
        self.regs = self._register_names()
        self.index = {r: k for k, r in enumerate(self.regs)}
        _check_programs(spec, self.carried)
        self.allocating = allocate and not self.carried
        self.kept = set(_kept_registers(spec)) if self.allocating else None
        self.name_fits = self._name_fits()
        # single_writer: register name -> its lane (the hint where a lane every writer fits)
        self.lane_of = {name: lane for name, lane in (lane_hint or {}).items()
                        if lane in self.name_fits.get(name, ())}
        # per program and statement: the inputs it reads; per lane: the inputs read on it
        inputs = set(spec.inputs)
        self.inputs_of = [[{x for t in st.terms for x in (t.a, t.b) if x in inputs}
                           for st in p.stmts] for p in spec.programs]
        self.lane_inputs = {}
        self.lane_affinity = lane_affinity

    def _register_names(self):
        """Inputs, then every result (a carried-state source as two banks "x@0", "x@1")."""
        regs = list(self.spec.inputs)
        for prog in self.spec.programs:
            for st in prog.stmts:
                for name in ([f"{st.dst}@0", f"{st.dst}@1"] if st.dst in self.banked
                             else [st.dst]):
                    if name not in regs:
                        regs.append(name)
        return regs

    def _name_fits(self):
        """single_writer: {register name: the lanes every statement writing it fits}."""
        name_fits = {}
        for kp, prog in enumerate(self.spec.programs):
            for st in prog.stmts:
                name = self.phys(st.dst, kp)
                if self.constrained(name):
                    name_fits[name] = [x for x in name_fits.get(name, self.fit(st))
                                       if x in self.fit(st)]
                    if not name_fits[name]:
                        raise ValueError(f"{self.spec.name}: {name}: no lane fits every "
                                         "statement writing it (single_writer)")
        return name_fits

    # ---- registers, lanes, microcode words ---------------------------------------------------
    def phys(self, dst, kp):
        """The register name a result of program kp is written to (before allocation)."""
        return f"{dst}@{kp % 2}" if dst in self.banked else dst

    def constrained(self, name):
        """single_writer: a register that keeps its lane."""
        return self.single_writer and (self.kept is None or name.split("@")[0] in self.kept)

    def addr(self, sym, k):
        """The register address symbol `sym` is read at (or written to) in program k."""
        if sym in self.carried:
            return self.index[f"{self.carried[sym]}@{(k - 1) % 2}"]
        if sym in self.banked:
            return self.index[f"{sym}@{k % 2}"]
        return self.index[sym]

    def fit(self, st):
        """The lanes statement st may go on (schedule's docstring: which lanes take what)."""
        if st.op == "recip":
            return [self.lanes + self.recip_formats.index(st.src_fmt)]
        return list(range(self.full)) if any(t.kind in ("vv", "vr") for t in st.terms) \
            else list(range(self.lanes))

    def instr(self, st, t, n, kp):
        """The microcode word of term n of statement st (program kp)."""
        name = self.spec.name
        if st.op == "recip":        # shl: the operand onto the lane's binary point
            if not 0 <= t.shl < 1 << SHL_BITS:
                raise ValueError(f"{name}: {st.dst}: reciprocal alignment {t.shl} out of range")
            return Instr(a=self.addr(t.a, kp), shl=t.shl, first=1, last=1,
                         dst=self.addr(st.dst, kp))
        for field, v, bits in (("shl", t.shl, SHL_BITS), ("shift", st.shift, SHIFT_BITS)):
            if not 0 <= v < 1 << bits:
                raise ValueError(f"{name}: {st.dst}: {field} {v} out of range")
        if t.kind == "vr":          # the lane rounds by shift - exp (left when negative)
            lo, hi = recip_exp_range(self.recip_src[t.b])
            if st.shift - lo >= 1 << SHIFT_BITS or hi - st.shift >= 1 << SHL_BITS:
                raise ValueError(f"{name}: {st.dst}: reciprocal shift {st.shift} - "
                                 f"exponent [{lo}, {hi}] out of range")
        return Instr(
            a=self.addr(t.a, kp) if t.a is not None and t.kind != "c" else 0,
            a_imm=int(t.kind == "c" or (t.kind == "vr" and t.a is None)),
            b=self.addr(t.b, kp) if t.kind in ("vv", "vr") else 0,
            b_mode={"vv": B_REG, "vr": B_REG, "vc": B_IMM, "c": B_ONE}[t.kind],
            imm=t.imm, neg=int(t.neg), shl=t.shl, first=int(n == 0),
            last=int(n == len(st.terms) - 1), shift=st.shift,
            sat=self.sat_widths.index(st.fmt.width), recip=int(t.kind == "vr"),
            dst=self.addr(st.dst, kp))

    # ---- the programs ------------------------------------------------------------------------
    def run(self) -> Schedule:
        """Schedule every program in order, then allocate, and the lane widths."""
        all_slots, lengths, finish_of, read_of, lanes_of = [], [], [], [], []
        prev = None                 # (finish slot per statement dst, length) of program k-1
        for kp, prog in enumerate(self.spec.programs):
            program = self._program(kp, prog, prev)
            # single_writer: first the placements that prefer lanes already reading the
            # statement's inputs (`_place`), kept where no placement is shorter
            affine = (True, False) if self.single_writer and self.lane_affinity else (False,)
            best = min((self._place(program, key_of, a) for a in affine
                        for key_of in _PRIORITIES), key=lambda r: r.length)
            self._bind_lanes(program, best)
            for k, lane in best.placed.items():
                self.lane_inputs.setdefault(lane, set()).update(self.inputs_of[kp][k])
            self._pad_for_reciprocals(program, best)
            stmts = program.stmts
            lanes_of.append({stmts[k].dst: lane for k, lane in best.placed.items()})
            all_slots.append(best.lane_slots)
            lengths.append(best.length)
            finish_of.append({stmts[k].dst: f for k, f in best.finish.items()})
            read_of.append({st.dst: program.read[k] for k, st in enumerate(stmts)})
            prev = (finish_of[-1], best.length)
        regs = self.regs
        if self.allocating:
            regs, all_slots = _allocate(self.spec, regs, all_slots, finish_of, read_of,
                                        self.lanes, lanes_of if self.single_writer else None)
        writers = self._writers(all_slots)
        all_slots = _inputs_on_a(all_slots, self.lanes, writers)
        return Schedule(registers=regs, slots=all_slots, lengths=lengths,
                        acc_width=self._accumulator_width(), banked=self.banked, width=self.width,
                        sat_widths=self.sat_widths, recip_formats=self.recip_formats,
                        reg_widths={r: self.fmt[r.split("@")[0]].width
                                    if r.split("@")[0] in self.fmt else self.width
                                    for r in regs},
                        finish=finish_of, writers=writers, lanes_of=lanes_of,
                        shift_ranges=self._shift_ranges(lanes_of))

    def _program(self, kp, prog, prev) -> _Program:
        """Program kp's dependences, lane fits, chains and carried-state floors."""
        stmts = prog.stmts
        prod = {st.dst: k for k, st in enumerate(stmts)}
        fits = []
        for st in stmts:
            name = self.phys(st.dst, kp)
            fits.append([self.lane_of[name]] if name in self.lane_of else
                        self.name_fits[name] if self.constrained(name) else self.fit(st))
        read = [RECIP_READ_SLOTS if st.op == "recip" else READ_SLOTS for st in stmts]
        deps = [{prod[x] for t in st.terms for x in (t.a, t.b) if x in prod} for st in stmts]
        users = [[] for _ in stmts]
        for k, d in enumerate(deps):
            for j in d:
                users[j].append(k)
        chain = [0] * len(stmts)
        for k in reversed(range(len(stmts))):
            chain[k] = len(stmts[k].terms) + max((chain[u] + read[k] for u in users[k]),
                                                 default=0)
        floor = {}
        if self.overlap and prev is not None:
            pfin, plen = prev
            for x, src in self.carried.items():
                if src in pfin:
                    floor[x] = max(0, pfin[src] + READ_SLOTS - plen)
        return _Program(kp, stmts, prod, fits, read, deps, chain, floor)

    def _order_terms(self, program, stmt, finish):
        """Terms sorted by when their operands are ready (carried state at its floor, a
        result READ_SLOTS after its producer's last term), and the statement's earliest
        start such that every term issues no earlier than its operands are readable."""
        prod, read = program.prod, program.read

        def ready(t):
            r = [program.floor.get(x, 0) for x in (t.a, t.b) if x in self.carried]
            return max([0] + r + [finish[prod[x]] + read[prod[x]]
                                  for x in (t.a, t.b) if x in prod])
        terms = sorted(stmt.terms, key=ready)
        return tuple(terms), max(0, max(ready(t) - n for n, t in enumerate(terms)))

    def _banked_reads(self, program, st, placed):
        """Per term of st: {bank lane: registers} it reads from the lanes' banks (inputs
        live in flip-flops: none)."""
        out = []
        for t in st.terms:
            syms = ([t.a] if st.op == "recip" else
                    [x for x, used in ((t.a, t.kind in ("vv", "vc", "vr")),
                                       (t.b, t.kind in ("vv", "vr"))) if used and x])
            reads = {}
            for x in syms:
                if x in program.prod and x not in self.carried:
                    reads.setdefault(placed[program.prod[x]], set()).add(x)
                else:
                    name = self.regs[self.addr(x, program.kp)]
                    if name in self.lane_of:
                        reads.setdefault(self.lane_of[name], set()).add(name)
            out.append(reads)
        return out

    def _place(self, program, key_of, affine=False) -> _Placement:
        """List-schedule program with one priority (_PRIORITIES): repeatedly the ready
        statement with the least key_of(start, chain, terms, index) goes on the lane where it
        can start first (with read_ports: the first start its bank reads fit). affine: among
        the lanes where it can start first, the one that already reads most of its inputs
        (in this program or an earlier one): an operand port's multiplexer over the input
        flip-flops then spans fewer of them (hw/datapath/regfile.py)."""
        stmts, deps = program.stmts, program.deps
        inputs_of = self.inputs_of[program.kp]
        reading = {lane: set(x) for lane, x in self.lane_inputs.items()}

        def shared(lane, k):            # the statement's inputs the lane already reads
            return len(inputs_of[k] & reading.get(lane, set())) if affine else 0
        n_lanes = self.lanes + len(self.recip_formats)
        lane_free = [0] * n_lanes
        finish, placed, ready_at = {}, {}, {}       # statement -> last slot, lane, (terms, ready)
        lane_slots = [[] for _ in range(n_lanes)]
        todo = set(range(len(stmts)))
        bank_reads = {}             # (bank lane, slot) -> registers read (read_ports)
        reads_of, port_start = {}, {}     # statement -> its bank reads, earliest start
        while todo:
            best = None
            for k in todo:
                if not deps[k] <= finish.keys():
                    continue
                if k not in ready_at:
                    ready_at[k] = self._order_terms(program, stmts[k], finish)
                terms, ready = ready_at[k]
                lane = min(program.fits[k],
                           key=lambda l: (max(lane_free[l], ready), -shared(l, k)))
                start = max(lane_free[lane], ready)
                if self.read_ports is not None:     # (reads only grow: the start only rises)
                    if k not in reads_of:
                        reads_of[k] = self._bank_reads_of(program, stmts[k], terms, placed)
                    start = max(start, port_start.get(k, 0))
                    while not self._fits_ports(bank_reads, reads_of[k], start):
                        start += 1
                    port_start[k] = start
                key = key_of(start, program.chain[k], len(stmts[k].terms), k)
                if best is None or key < best[0]:
                    best = (key, k, lane, start)
            _, k, lane, start = best
            todo.discard(k)
            st = replace(stmts[k], terms=ready_at[k][0])
            sl = lane_slots[lane]
            sl.extend([None] * (start - len(sl)))
            sl.extend(self.instr(st, t, n, program.kp) for n, t in enumerate(st.terms))
            lane_free[lane] = start + len(st.terms)
            finish[k] = start + len(st.terms) - 1
            if self.read_ports is not None:
                for n, term in enumerate(reads_of[k]):
                    for b, rs in term.items():
                        bank_reads.setdefault((b, start + n), set()).update(rs)
            placed[k] = lane
            reading.setdefault(lane, set()).update(inputs_of[k])
        length = max(lane_free)
        for sl in lane_slots:
            sl.extend([None] * (length - len(sl)))
        return _Placement(length, lane_slots, finish, placed)

    def _bank_reads_of(self, program, stmt, terms, placed):
        """_banked_reads of stmt with its terms in issue order; ValueError if one term reads
        more registers of one bank than it has read ports."""
        reads = self._banked_reads(program, replace(stmt, terms=terms), placed)
        for term in reads:
            for b, rs in term.items():
                if len(rs) > self.read_ports:
                    raise ValueError(
                        f"{self.spec.name}: {stmt.dst} multiplies two registers of lane "
                        f"{b}'s bank: {self.read_ports} read port(s) cannot fetch both in "
                        "one slot")
        return reads

    def _fits_ports(self, bank_reads, reads, start):
        """The bank reads of a statement starting at `start` stay within read_ports."""
        return all(len(bank_reads.get((b, start + n), set()) | rs) <= self.read_ports
                   for n, term in enumerate(reads) for b, rs in term.items())

    def _bind_lanes(self, program, best):
        """single_writer: the registers this program writes keep the lanes it gave them."""
        for k, lane in best.placed.items():
            name = self.phys(program.stmts[k].dst, program.kp)
            if self.constrained(name):
                if self.lane_of.setdefault(name, lane) != lane:
                    raise ValueError(f"{self.spec.name}: {name} written by two lanes in "
                                     f"program {program.kp} (single_writer)")

    @staticmethod
    def _pad_for_reciprocals(program, best):
        """A reciprocal result nobody reads later (an output, or a pivot kept for its flag)
        must be written by the last MAC write-back, cycle length + READ_SLOTS (the capture
        reads the registers, and the pivot flag, the cycle after): pad with idle slots."""
        need = max([f + program.read[k] - READ_SLOTS + 1 for k, f in best.finish.items()
                    if program.read[k] > READ_SLOTS], default=0)
        if need > best.length:
            for sl in best.lane_slots:
                sl.extend([None] * (need - best.length))
            best.length = need

    def _writers(self, all_slots):
        """{register index: the lanes whose results write it (sorted)}."""
        writers = {}
        for prog in all_slots:
            for lane, sl in enumerate(prog):
                for ins in sl:
                    if ins is not None and ins.last and lane not in writers.setdefault(ins.dst,
                                                                                      []):
                        writers[ins.dst].append(lane)
        writers = {r: tuple(sorted(w)) for r, w in writers.items()}
        if self.single_writer and any(len(w) > 1 for w in writers.values()):
            raise AssertionError(f"{self.spec.name}: a register with two writer lanes "
                                 "(single_writer)")
        return writers

    def _accumulator_width(self):
        """The accumulator width: _acc_width, widened where a reciprocal product may shift
        left by exp - shift."""
        acc = _acc_width(self.spec.programs, self.width)
        for prog in self.spec.programs:
            for st in prog.stmts:
                for t in st.terms:
                    if t.kind == "vr":
                        lo, hi = recip_exp_range(self.recip_src[t.b])
                        left = max(0, hi - st.shift)
                        acc = max(acc, self.width + recip_mant_bits() + left + 2,
                                  st.shift - lo + 2)
        return acc

    def _shift_ranges(self, lanes_of):
        """{MAC lane: (largest shl, smallest shift, largest shift)}: what each lane's
        shifters must cover, reciprocal products' exponents included."""
        ranges = {}
        for kp, prog in enumerate(self.spec.programs):
            for st in prog.stmts:
                if st.op != "mac":
                    continue
                shl, shift = ranges.setdefault(lanes_of[kp][st.dst], ([0], []))
                for t in st.terms:
                    if t.kind == "vr":  # the lane shifts by shift - exp, left when negative
                        lo, hi = recip_exp_range(self.recip_src[t.b])
                        shift += [max(st.shift - hi, 0), max(st.shift - lo, 0)]
                        shl += [max(lo - st.shift, 0), max(hi - st.shift, 0)]
                    else:
                        shift.append(st.shift)
                        shl.append(t.shl)
        return {lane: (max(shl), min(shift), max(shift)) for lane, (shl, shift) in ranges.items()}

def _inputs_on_a(all_slots, mac_lanes, writers):
    """The microcode with every register x register term that multiplies an input (a register
    no lane writes) by a lane's result reading the input on a. The product is the same either
    way; this way the b ports read few inputs, and each operand port's multiplexer over the
    input flip-flops spans only the inputs that port reads (hw/datapath/regfile.py: in the
    Panda's task-space unit a b port then reads 7-14 of its 148 inputs instead of 47-64, and
    the whole step takes 3,146 fewer LUTs, docs/RESULTS.md)."""
    def oriented(ins):
        if (ins is None or ins.a_imm or ins.b_mode != B_REG or ins.recip
                or ins.b in writers or ins.a not in writers):
            return ins
        return replace(ins, a=ins.b, b=ins.a)
    return [[[oriented(ins) for ins in lane] if lane_no < mac_lanes else lane
             for lane_no, lane in enumerate(prog)] for prog in all_slots]


def _lane_hint_of(free, order, lanes, full, relabel):
    """{register name: lane} for single_writer from the unconstrained schedule `free`: each
    register takes the lane of the first program in `order` writing it. relabel: lanes of one
    kind are interchangeable (full lanes among themselves, constant lanes too), so each
    program's lanes are first renamed to agree with the longest program's on the most
    registers they both write (an assignment problem), which leaves fewer conflicts."""
    def name(dst, kp):
        return f"{dst}@{kp % 2}" if dst in free.banked else dst
    ref = max(range(len(free.lengths)), key=lambda k: free.lengths[k])
    ref_lane = {name(d, ref): lane for d, lane in free.lanes_of[ref].items()}
    hint = {}
    for kp in order:
        perm = {}
        if relabel and kp != ref:
            from scipy.optimize import linear_sum_assignment
            for kind in (range(full), range(full, lanes)):
                kind = list(kind)
                if len(kind) < 2:
                    continue
                agree = [[0] * len(kind) for _ in kind]
                for d, lane in free.lanes_of[kp].items():
                    other = ref_lane.get(name(d, kp))
                    if lane in kind and other in kind:
                        agree[kind.index(lane)][kind.index(other)] += 1
                rows, cols = linear_sum_assignment(agree, maximize=True)
                perm.update({kind[r]: kind[c] for r, c in zip(rows, cols)})
        for d, lane in free.lanes_of[kp].items():
            hint.setdefault(name(d, kp), perm.get(lane, lane))
    return hint


def _kept_registers(spec) -> list:
    """Registers `_allocate` never shares: inputs (written at accept), outputs (read at
    capture) and every value one program leaves for another (read by a program that does
    not make it)."""
    kept = list(spec.inputs) + [x for x in spec.outputs if x not in spec.inputs]
    made = [{st.dst for st in p.stmts} for p in spec.programs]
    used = [{x for st in p.stmts for t in st.terms for x in (t.a, t.b) if x} for p in
            spec.programs]
    everything = set().union(*made)
    kept += sorted({x for mj, uj in zip(made, used) for x in uj - mj if x in everything}
                   - set(kept))
    return kept


def _allocate(spec, names, all_slots, finish_of, read_of, mac_lanes, lanes_of=None):
    """Register allocation by lifetime (linear scan over an interval graph: optimal).

    A result of program k is written in cycle finish + read + 1 after the item's first slot
    (its lane's latency; the operand fetch of slot t happens in cycle t + 1) and last read in
    cycle t_last + 1. A register may take a new value written after the old value's last read
    (strictly: in the write cycle the bypass would hand the new value to a reader of the old).
    Inputs (written at accept) and outputs (read at capture) keep their own registers, the
    same in every program. lanes_of (single_writer): per program, dst -> its statement's
    lane; a register is then shared only by results of one lane (one bank per lane).
    -> (register names, microcode with physical addresses)."""
    import heapq
    pinned = _kept_registers(spec)
    phys_names = list(pinned)
    old_index = {r: k for k, r in enumerate(names)}
    new_slots = []
    temps = {}                          # pool (a lane, or 0) -> its physical registers
    for kp, lane_slots in enumerate(all_slots):
        last_read = {}
        for lane_no, lane in enumerate(lane_slots):
            for t, ins in enumerate(lane):
                if ins is None:
                    continue
                reads = [] if ins.a_imm else [ins.a]
                if lane_no < mac_lanes and ins.b_mode == B_REG:
                    reads.append(ins.b)
                for r in reads:
                    last_read[r] = max(last_read.get(r, -1), t + 1)
        results = sorted((f + read_of[kp][d] + 1, d) for d, f in finish_of[kp].items()
                         if d not in pinned)
        # heaps of (last read cycle, physical register): every temporary is free at the start
        free = {pool: [(-1, r) for r in regs] for pool, regs in temps.items()}
        where = {old_index[x]: k for k, x in enumerate(pinned)}
        for w, d in results:
            pool = lanes_of[kp][d] if lanes_of else 0
            heap = free.setdefault(pool, [])
            if heap and heap[0][0] < w:
                _, reg = heapq.heappop(heap)
            else:
                reg = len(phys_names)
                phys_names.append(f"t{len(phys_names) - len(pinned)}")
                temps.setdefault(pool, []).append(reg)
            where[old_index[d]] = reg
            heapq.heappush(heap, (last_read.get(old_index[d], w), reg))
        new_slots.append([[None if ins is None else replace(
            ins, a=0 if ins.a_imm else where[ins.a],
            b=where[ins.b] if lane_no < mac_lanes and ins.b_mode == B_REG else 0,
            dst=where[ins.dst]) for ins in lane] for lane_no, lane in enumerate(lane_slots)])
    return phys_names, new_slots


def recip_exp_max(src) -> int:
    """Largest exponent of a reciprocal of an operand in format src."""
    from golden.fixed.datapath.reciprocal import exp_range
    return exp_range(src.width, src.frac)[1]


def recip_exp_range(src) -> tuple:
    """Exponent range of a reciprocal of an operand in format src."""
    from golden.fixed.datapath.reciprocal import exp_range
    return exp_range(src.width, src.frac)


def recip_mant_bits() -> int:
    from golden.fixed.datapath.reciprocal import MANT_FRAC
    return MANT_FRAC + 2


def _check_programs(spec, carried):
    """The first program reads no carried state; no program writes carried state; a program
    reads only carried state its predecessor writes."""
    if spec.programs and any(x in carried for st in spec.programs[0].stmts for t in st.terms
                             for x in (t.a, t.b)):
        raise ValueError(f"{spec.name}: the first link's program reads carried state")
    for k, prog in enumerate(spec.programs):
        written = {st.dst for st in prog.stmts}
        if written & set(carried):
            raise ValueError(f"{spec.name}: program {k} writes carried state "
                             f"{written & set(carried)}")
        if k + 1 < len(spec.programs):
            read = {x for st in spec.programs[k + 1].stmts for t in st.terms for x in (t.a, t.b)}
            missing = {carried[x] for x in read & set(carried)} - written
            if missing:
                raise ValueError(f"{spec.name}: program {k + 1} reads {missing}, which program "
                                 f"{k} does not write")


def critical_path(program) -> int:
    """Issue slots of `program` with unlimited lanes: every statement as early as its operands
    allow (terms in operand-ready order, MAC results READ_SLOTS and reciprocals
    RECIP_READ_SLOTS after their last term), the lower bound any lane count can reach."""
    finish, lat = {}, {}
    for st in program.stmts:
        ready = sorted(max([0] + [finish[x] + lat[x] for x in (t.a, t.b) if x in finish])
                       for t in st.terms)
        start = max([0] + [r - k for k, r in enumerate(ready)])
        finish[st.dst] = start + len(st.terms) - 1
        lat[st.dst] = RECIP_READ_SLOTS if st.op == "recip" else READ_SLOTS
    return max(finish.values(), default=-1) + 1
