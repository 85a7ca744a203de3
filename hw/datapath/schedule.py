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
             _lane_hint: dict | None = None) -> Schedule:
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
    of one bank needs read_ports >= 2 (ValueError)."""
    if single_writer and lanes == 1:    # one MAC lane (reciprocals have their own): holds
        single_writer = False
    if single_writer and _lane_hint is None:
        free = schedule(spec, lanes, overlap, full, allocate)
        by_length = sorted(range(len(free.lengths)), key=lambda k: -free.lengths[k])
        orders = ([list(lane_priority)] if lane_priority is not None else
                  [[lead] + by_length for lead in by_length])
        hints = [{}] if lane_priority is None else []
        for order in orders:
            for relabel in (False, True):
                hints.append(_lane_hint_of(free, order, lanes, full, relabel))
        return min((schedule(spec, lanes, overlap, full, allocate, True, None, read_ports, h)
                    for h in hints), key=lambda sch: sum(sch.lengths))
    if read_ports is not None and (not single_writer or read_ports < 1):
        raise ValueError(f"{spec.name}: read_ports={read_ports} needs single_writer and >= 1")
    full = lanes if full is None else full
    if not 1 <= full <= lanes:
        raise ValueError(f"{spec.name}: {full} full lanes of {lanes}")
    carried = dict(spec.carry)
    banked = set(carried.values())
    fmt = formats_of(spec)
    width = max(f.width for f in fmt.values())
    sat_widths = tuple(sorted({st.fmt.width for p in spec.programs for st in p.stmts
                               if st.op == "mac"} or {width}))
    recip_formats = tuple(sorted({st.src_fmt for p in spec.programs for st in p.stmts
                                  if st.op == "recip"}, key=lambda f: (f.width, f.frac)))
    recip_src = {st.dst: st.src_fmt for p in spec.programs for st in p.stmts if st.op == "recip"}
    regs = list(spec.inputs)
    for prog in spec.programs:
        for st in prog.stmts:
            for name in ([f"{st.dst}@0", f"{st.dst}@1"] if st.dst in banked else [st.dst]):
                if name not in regs:
                    regs.append(name)
    index = {r: k for k, r in enumerate(regs)}
    _check_programs(spec, carried)
    allocating = allocate and not carried
    kept = set(_kept_registers(spec)) if allocating else None

    def phys(dst, kp):
        """The register name a result of program kp is written to (before allocation)."""
        return f"{dst}@{kp % 2}" if dst in banked else dst

    def constrained(name):          # single_writer: a register that keeps its lane
        return single_writer and (kept is None or name.split("@")[0] in kept)

    def addr(sym, k):
        if sym in carried:
            return index[f"{carried[sym]}@{(k - 1) % 2}"]
        if sym in banked:
            return index[f"{sym}@{k % 2}"]
        return index[sym]

    def instr(st, t, n, kp):
        """The microcode word of term n of statement st (program kp)."""
        if st.op == "recip":        # shl: the operand onto the lane's binary point
            if not 0 <= t.shl < 1 << SHL_BITS:
                raise ValueError(f"{spec.name}: {st.dst}: reciprocal alignment {t.shl} "
                                 "out of range")
            return Instr(a=addr(t.a, kp), shl=t.shl, first=1, last=1, dst=addr(st.dst, kp))
        for name, v, bits in (("shl", t.shl, SHL_BITS), ("shift", st.shift, SHIFT_BITS)):
            if not 0 <= v < 1 << bits:
                raise ValueError(f"{spec.name}: {st.dst}: {name} {v} out of range")
        if t.kind == "vr":          # the lane rounds by shift - exp (left when negative)
            lo, hi = recip_exp_range(recip_src[t.b])
            if st.shift - lo >= 1 << SHIFT_BITS or hi - st.shift >= 1 << SHL_BITS:
                raise ValueError(f"{spec.name}: {st.dst}: reciprocal shift {st.shift} - "
                                 f"exponent [{lo}, {hi}] out of range")
        return Instr(
            a=addr(t.a, kp) if t.a is not None and t.kind != "c" else 0,
            a_imm=int(t.kind == "c" or (t.kind == "vr" and t.a is None)),
            b=addr(t.b, kp) if t.kind in ("vv", "vr") else 0,
            b_mode={"vv": B_REG, "vr": B_REG, "vc": B_IMM, "c": B_ONE}[t.kind],
            imm=t.imm, neg=int(t.neg), shl=t.shl, first=int(n == 0),
            last=int(n == len(st.terms) - 1), shift=st.shift,
            sat=sat_widths.index(st.fmt.width), recip=int(t.kind == "vr"),
            dst=addr(st.dst, kp))

    def fit(st):
        if st.op == "recip":
            return [lanes + recip_formats.index(st.src_fmt)]
        return list(range(full)) if any(t.kind in ("vv", "vr") for t in st.terms) \
            else list(range(lanes))
    name_fits = {}                  # single_writer: the lanes every writer of a register fits
    for kp, prog in enumerate(spec.programs):
        for st in prog.stmts:
            name = phys(st.dst, kp)
            if constrained(name):
                name_fits[name] = [x for x in name_fits.get(name, fit(st)) if x in fit(st)]
                if not name_fits[name]:
                    raise ValueError(f"{spec.name}: {name}: no lane fits every statement "
                                     "writing it (single_writer)")
    lane_of = {name: lane for name, lane in (_lane_hint or {}).items()
               if lane in name_fits.get(name, ())}   # single_writer: register name -> lane

    all_slots, lengths = [], []
    finish_of, read_of = [], []     # per program: dst -> last slot, dst -> read latency
    lanes_of = []                   # per program: dst -> the lane of its statement
    prev = None                     # (finish slot per statement dst, length) of program k-1
    n_lanes = lanes + len(recip_formats)
    for kp, prog in enumerate(spec.programs):
        stmts = prog.stmts
        prod = {st.dst: k for k, st in enumerate(stmts)}
        fits = []
        for st in stmts:
            name = phys(st.dst, kp)
            fits.append([lane_of[name]] if name in lane_of else
                        name_fits[name] if constrained(name) else fit(st))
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
        if overlap and prev is not None:
            pfin, plen = prev
            for x, src in carried.items():
                if src in pfin:
                    floor[x] = max(0, pfin[src] + READ_SLOTS - plen)

        def order_terms(stmt, finish):
            """Terms sorted by when their operands are ready (carried state at its floor, a
            result READ_SLOTS after its producer's last term), and the statement's earliest
            start such that every term issues no earlier than its operands are readable."""
            def ready(t):
                r = [floor.get(x, 0) for x in (t.a, t.b) if x in carried]
                return max([0] + r + [finish[prod[x]] + read[prod[x]]
                                      for x in (t.a, t.b) if x in prod])
            terms = sorted(stmt.terms, key=ready)
            return tuple(terms), max(0, max(ready(t) - n for n, t in enumerate(terms)))

        def banked_reads(st, placed):
            """Per term of st: {bank lane: registers} it reads from the lanes' banks (inputs
            live in flip-flops: none)."""
            out = []
            for t in st.terms:
                syms = ([t.a] if st.op == "recip" else
                        [x for x, used in ((t.a, t.kind in ("vv", "vc", "vr")),
                                           (t.b, t.kind in ("vv", "vr"))) if used and x])
                reads = {}
                for x in syms:
                    if x in prod and x not in carried:
                        reads.setdefault(placed[prod[x]], set()).add(x)
                    else:
                        name = regs[addr(x, kp)]
                        if name in lane_of:
                            reads.setdefault(lane_of[name], set()).add(name)
                out.append(reads)
            return out

        # Priority variants (the list scheduler is a heuristic): keep the shortest schedule.
        def place(key_of):
            lane_free = [0] * n_lanes
            finish = {}
            lane_slots = [[] for _ in range(n_lanes)]
            placed = {}                 # statement -> lane
            todo = set(range(len(stmts)))
            ready_at = {}
            bank_reads = {}             # (bank lane, slot) -> registers read (read_ports)
            reads_of, port_start = {}, {}     # statement -> its bank reads, earliest start

            def fits_ports(reads, start):
                return all(len(bank_reads.get((b, start + n), set()) | rs) <= read_ports
                           for n, term in enumerate(reads) for b, rs in term.items())
            while todo:
                best = None
                for k in todo:
                    if not deps[k] <= finish.keys():
                        continue
                    if k not in ready_at:
                        ready_at[k] = order_terms(stmts[k], finish)
                    terms, ready = ready_at[k]
                    lane = min(fits[k], key=lambda l: max(lane_free[l], ready))
                    start = max(lane_free[lane], ready)
                    if read_ports is not None:  # (reads only grow: the start only rises)
                        if k not in reads_of:
                            reads_of[k] = banked_reads(replace(stmts[k], terms=terms), placed)
                            for term in reads_of[k]:
                                for b, rs in term.items():
                                    if len(rs) > read_ports:
                                        raise ValueError(
                                            f"{spec.name}: {stmts[k].dst} multiplies two "
                                            f"registers of lane {b}'s bank: {read_ports} read "
                                            "port(s) cannot fetch both in one slot")
                        start = max(start, port_start.get(k, 0))
                        while not fits_ports(reads_of[k], start):
                            start += 1
                        port_start[k] = start
                    key = key_of(start, chain[k], len(stmts[k].terms), k)
                    if best is None or key < best[0]:
                        best = (key, k, lane, start)
                _, k, lane, start = best
                todo.discard(k)
                st = replace(stmts[k], terms=ready_at[k][0])
                sl = lane_slots[lane]
                sl.extend([None] * (start - len(sl)))
                sl.extend(instr(st, t, n, kp) for n, t in enumerate(st.terms))
                lane_free[lane] = start + len(st.terms)
                finish[k] = start + len(st.terms) - 1
                if read_ports is not None:
                    for n, term in enumerate(reads_of[k]):
                        for b, rs in term.items():
                            bank_reads.setdefault((b, start + n), set()).update(rs)
                placed[k] = lane
            length = max(lane_free)
            for sl in lane_slots:
                sl.extend([None] * (length - len(sl)))
            return length, lane_slots, finish, placed
        length, lane_slots, finish, placed = min(
            (place(key_of) for key_of in _PRIORITIES), key=lambda r: r[0])
        for k, lane in placed.items():
            name = phys(stmts[k].dst, kp)
            if constrained(name):
                if lane_of.setdefault(name, lane) != lane:
                    raise ValueError(f"{spec.name}: {name} written by two lanes in program "
                                     f"{kp} (single_writer)")
        lanes_of.append({stmts[k].dst: lane for k, lane in placed.items()})
        # A reciprocal result nobody reads later (an output, or a pivot kept for its flag) must
        # be written by the last MAC write-back, cycle length + READ_SLOTS (the capture reads
        # the registers, and the pivot flag, the cycle after): pad the program with idle slots.
        need = max([f + read[k] - READ_SLOTS + 1 for k, f in finish.items()
                    if read[k] > READ_SLOTS], default=0)
        if need > length:
            for sl in lane_slots:
                sl.extend([None] * (need - length))
            length = need
        all_slots.append(lane_slots)
        lengths.append(length)
        finish_of.append({stmts[k].dst: f for k, f in finish.items()})
        read_of.append({st.dst: read[k] for k, st in enumerate(stmts)})
        prev = (finish_of[-1], length)
    if allocating:
        regs, all_slots = _allocate(spec, regs, all_slots, finish_of, read_of, lanes,
                                    lanes_of if single_writer else None)
    writers = {}
    for prog in all_slots:
        for lane, sl in enumerate(prog):
            for ins in sl:
                if ins is not None and ins.last and lane not in writers.setdefault(ins.dst, []):
                    writers[ins.dst].append(lane)
    writers = {r: tuple(sorted(w)) for r, w in writers.items()}
    if single_writer and any(len(w) > 1 for w in writers.values()):
        raise AssertionError(f"{spec.name}: a register with two writer lanes (single_writer)")
    acc = _acc_width(spec.programs, width)
    for prog in spec.programs:          # a reciprocal product may shift left by exp - shift
        for st in prog.stmts:
            for t in st.terms:
                if t.kind == "vr":
                    lo, hi = recip_exp_range(recip_src[t.b])
                    left = max(0, hi - st.shift)
                    acc = max(acc, width + recip_mant_bits() + left + 2, st.shift - lo + 2)
    ranges = {}                         # what each MAC lane's shifters must cover
    for kp, prog in enumerate(spec.programs):
        for st in prog.stmts:
            if st.op != "mac":
                continue
            shl, shift = ranges.setdefault(lanes_of[kp][st.dst], ([0], []))
            for t in st.terms:
                if t.kind == "vr":      # the lane shifts by shift - exp, left when negative
                    lo, hi = recip_exp_range(recip_src[t.b])
                    shift += [max(st.shift - hi, 0), max(st.shift - lo, 0)]
                    shl += [max(lo - st.shift, 0), max(hi - st.shift, 0)]
                else:
                    shift.append(st.shift)
                    shl.append(t.shl)
    shift_ranges = {lane: (max(shl), min(shift), max(shift))
                    for lane, (shl, shift) in ranges.items()}
    return Schedule(registers=regs, slots=all_slots, lengths=lengths, acc_width=acc,
                    banked=banked, width=width, sat_widths=sat_widths,
                    recip_formats=recip_formats,
                    reg_widths={r: fmt[r.split("@")[0]].width if r.split("@")[0] in fmt
                                else width for r in regs},
                    finish=finish_of, writers=writers, lanes_of=lanes_of,
                    shift_ranges=shift_ranges)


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
