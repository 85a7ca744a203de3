"""Microcoded multiply-accumulate engine: the datapath of every program unit.

A unit (pose, velocity, ..., the task space) is described once in golden/fixed/<unit>.py as
programs of rounded sums of products (golden.fixed.datapath.program): one per link for the dataflow
units, one per item kind for the task-space unit (meta.link is the program index). Here those
very programs are scheduled (hw/datapath/schedule.py) onto the unit's MacLane multipliers (`lanes` =
full lanes, or (full, constant): a constant lane multiplies only by an immediate,
hw/datapath/mac.py, and takes only statements without a register x register product) and reciprocal
lanes (hw.datapath.reciprocal.ReciprocalLane, for reciprocal statements), and stored as microcode in
a ROM per lane, with the robot's constants as immediates: the robot-specific part of the RTL is
generated data. Registers and lanes are as wide as the unit's widest format; each statement
saturates to its own format's width. The scheduler issues a statement's terms in the order their
operands become ready (the sum is exact, so the order does not change the result), each term no
earlier than READ_SLOTS after the statement that produces its operand; the operand fetch takes a
result that is being written back straight from the lane (bypass).

`DataflowUnit` contract (one per unit, instantiated by hw/<unit>.py):
    i      In  stream: payload {meta, <in_fields> (signed 32 each)}
    o      Out stream: payload {meta, <out_fields>}; fields that are not unit results are passed
                       through from the input item unchanged
    busy   Out       the unit holds an item (for the no-pipelining ablation's idle test)
    meta = {link (robot link index), mask (consumer bits), flags (status bits)}; a saturation
    inside the unit ORs FLAG_OVERFLOW into flags.

Per item: `slots[link]` issue cycles, the first in the cycle the item is accepted (its ROM
word is read then, its operands the next cycle), then LAT_SLOTS cycles until every result is
written back, then the result is captured into the output register (the next item may be
accepted in that same cycle). The carried state (the previous link's pose, velocity, ...) is
never copied: its source registers have two banks, alternate links write alternate banks and
read the other one (see `schedule`).

Overlap (`overlap=True`, the pipelined build; used where it shortens the unit's pass): the
unit accepts the next item as soon as the current one has issued its last slot, so its
write-back overlaps the next item's issue and back-to-back items are `slots[link]` cycles
apart (or, for a next program shorter than the drain left, when the drain has caught up).
This is safe because a term reading carried state issues no earlier than the previous item's
write of it reaches the operand fetch (the scheduler's per-symbol floor, from the previous
link's schedule), the other bank is not written by the next item, the next item's first
write-back lands no earlier than the current item's capture, the next item's drain starts no
earlier than that capture (a one-slot program is accepted only when the drain is over and
starts its own drain at once), which cannot stall (the next item is accepted only while the
output register is free), and the item's meta and pass-through words move to drain registers
when its drain starts. No stall can happen inside a run: the output register is the only place
an item waits.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from amaranth.hdl import Array, Cat, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, memory, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import FLAG_BITS, FLAG_OVERFLOW, FLAG_PIVOT, IMM_BITS, WORD
from hw.datapath.mac import SHIFT_BITS, SHL_BITS, MacLane, sat_bits
from hw.datapath.reciprocal import ReciprocalLane
from hw.datapath import regfile
from hw.datapath.schedule import B_IMM, B_REG, IDLE, LAT_SLOTS
from hw.datapath.schedule import schedule as _schedule

LINK_BITS = 4
# LUT-RAM banks per lane (hw/datapath/regfile.py) with one writer lane per register, or
# with registers the lanes write on different links (BY_LINK: only for units whose items run
# their programs in order, the dataflow units), or flip-flops
BY_LINK = "ram_by_link"
REGFILES = ("ram", BY_LINK, "ff")
AUTO = "auto"                   # "ram" or BY_LINK, per unit: choose_regfile
MASK_BITS = 5
META = data.StructLayout({"link": unsigned(LINK_BITS), "mask": unsigned(MASK_BITS),
                          "flags": unsigned(FLAG_BITS)})


_SCHEDULES = {}


def schedule(spec, lanes, **options):
    """hw.datapath.schedule.schedule, remembered per process by the spec's content (a unit is
    built many times over a test run; a task-space schedule takes seconds)."""
    import hashlib
    import pickle
    key = (hashlib.sha256(pickle.dumps(spec)).hexdigest(), lanes, tuple(sorted(
        (k, tuple(v) if isinstance(v, list) else v) for k, v in options.items())))
    if key not in _SCHEDULES:
        _SCHEDULES[key] = _schedule(spec, lanes, **options)
    return _SCHEDULES[key]


def payload_layout(fields, widths=None):
    """Stream payload {meta, one signed word per field}; widths: {field: bits} (default WORD)."""
    widths = widths or {}
    return data.StructLayout({"meta": META,
                              **{f: signed(widths.get(f, WORD)) for f in fields}})


def bank_write_layout(banks: int, depth: int):
    """DataflowUnit's bank_write port: word k of data is written at addr of input bank k
    while en is high (hw/datapath/regfile.py, input banks)."""
    return data.StructLayout({"en": 1, "addr": unsigned(max(1, (depth - 1).bit_length())),
                              "data": data.ArrayLayout(signed(WORD), banks)})


def instr_layout(reg_bits, sat_widths=(WORD,), plan=None):
    """Microcode word layout (one field per Instr field; with a RAM register file's plan,
    hw.datapath.regfile.RegisterPlan, the operands' group and address fields too)."""
    extra = {} if plan is None else plan.field_shapes()
    return data.StructLayout({
        "valid": 1, "a": unsigned(reg_bits), "a_imm": 1, "b": unsigned(reg_bits),
        "b_mode": unsigned(2), "imm": signed(IMM_BITS), "neg": 1, "shl": unsigned(SHL_BITS),
        "first": 1, "last": 1, "shift": unsigned(SHIFT_BITS),
        "sat": unsigned(sat_bits(sat_widths)), "recip": 1, "dst": unsigned(reg_bits), **extra})


@dataclass
class _Control:
    """The control signals DataflowUnit's capture, accept and datapath share (its _control
    makes them): the ROM address, the per-link program start / bank / length tables, the
    accept handshake and its link, the issued-slot flag, the output register, whether it may
    capture, the sticky saturation and pivot flags, the pass-through fields."""
    pc: Signal
    start_of: Array
    bank_of: Array
    length_of: Array
    accepting: object
    link_in: object
    issued: Signal
    out_valid: Signal
    out_payload: object
    can_capture: object
    saturated: Signal
    pivot: Signal
    through: list


def cycles_per_link(sched, overlap) -> list:
    """Cycles between accepting an item and the next one back to back, per program of `sched`
    (the next being the following link, cyclically): the issue slots, plus the write-back
    unless the unit overlaps it with the next item, which it does only as far as the next
    program issues for longer than the drain left (DataflowUnit's elaborate)."""
    n = sched.lengths
    if not overlap:
        return [max(1, x) + LAT_SLOTS for x in n]
    return [max(1, x) + max(0, LAT_SLOTS + 1 - max(1, n[(k + 1) % len(n)]))
            for k, x in enumerate(n)]


def plan_schedule(spec, regfile, overlap, lanes, full, allocate=False, lane_priority=None,
                  read_ports=None):
    """(schedule, overlap used) of a DataflowUnit: `spec` scheduled on `lanes` lanes (`full`
    of them full) for register file `regfile` ("ram": one writer lane per register; BY_LINK
    and "ff": any lane may write any register). Overlap (the next item accepted while this
    one drains, DataflowUnit's elaborate) needs no statement writing an input register, and
    is used only where it shortens the unit's pass."""
    one = regfile == "ram"

    def made(with_overlap):
        return schedule(spec, lanes, overlap=with_overlap, full=full, allocate=allocate,
                        single_writer=one, lane_priority=lane_priority, read_ports=read_ports)
    plain = made(False)
    writes_input = set(spec.inputs) & {s.dst for p in spec.programs for s in p.stmts}
    if not overlap or writes_input:
        return plain, False
    over = made(True)
    if sum(cycles_per_link(over, True)) >= sum(cycles_per_link(plain, False)):
        return plain, False
    return over, True


def _no_later(planned, reference) -> bool:
    """Whether the (schedule, overlap) `planned` makes no item later than `reference`: the
    same overlap decision, and no program with more issue slots or more cycles to the next
    item."""
    (a, a_over), (b, b_over) = planned, reference
    return (a_over == b_over and all(x <= y for x, y in zip(a.lengths, b.lengths))
            and all(x <= y for x, y in zip(cycles_per_link(a, a_over),
                                           cycles_per_link(b, b_over))))


def choose_regfile(spec, overlap, **options) -> str:
    """"ram" if one writer lane per register makes no item of the unit later than the
    flip-flop file's schedule (`_no_later`), else BY_LINK, which takes that very schedule
    (for units whose items run their programs in order: the dataflow units, the only ones
    built with "auto"). options: plan_schedule's. Both are LUT-RAM files, smaller than
    flip-flops (whose operand multiplexers span every register: per dataflow unit 22-44 %
    fewer LUTs, docs/RESULTS.md); "ram" is the smaller of the two (a register in one bank,
    fewer banks per operand port) but may lengthen some programs. Every cycle count of the
    flip-flop build is kept."""
    return ("ram" if _no_later(plan_schedule(spec, "ram", overlap, **options),
                               plan_schedule(spec, "ff", overlap, **options)) else BY_LINK)


class DataflowUnit(wiring.Component):
    """A program unit (module docstring: ports, meta, timing, overlap). spec:
    golden.fixed.datapath.program.UnitSpec; n_links: links of the robot; in_fields / out_fields: the
    stream words in order (32 bits in; out: a spec output is as wide as its format, a
    pass-through word 32 bits); lanes: full MAC lanes, or (full, constant) lanes. Reciprocal
    statements get one reciprocal lane per lane format (golden.fixed.datapath.program
    UnitBuilder.recip: operands of several formats may share one, shifted onto its binary point).
    regfile: "ff" (flip-flops behind a multiplexer per operand), "ram" (LUT-RAM banks, one per
    lane: hw/datapath/regfile.py; the scheduler then keeps one writer lane per register,
    lane_priority telling it which programs choose the lanes first; read_ports: None gives
    every operand port that reads a bank its own copy, k shares k read ports per bank, the
    scheduler reading at most k distinct registers of a bank per slot; needs a unit that does
    not overlap items), BY_LINK (LUT-RAM banks with the flip-flop file's schedule: a register
    that lanes write on different links lives in each of their banks, and each read takes
    the bank of the write it meets, hw.datapath.regfile.read_sources; only for a unit whose
    items run its programs in index order, cyclically, as the dataflow units' links do) or
    "auto" (`choose_regfile`: "ram" where it makes no link's program longer than "ff" does,
    else BY_LINK; `self.regfile` is the one chosen). The dataflow unit classes default to
    "auto" (hw.dataflow.top.Dataflow passes hw.datapath.lanes.choose_regfiles' choice): one
    writer lane per register lengthens some of their per-link programs (up to +17 % on a UR
    arm's velocity pass), not all; the task-space and trajectory units use "ram" (the gate
    picks the task-space programs a step runs, so their order is not fixed). Refuses a spec
    whose inputs are not all in the input stream, and (schedule) programs that break the
    carried-state rules.
    input_banks: (banks, depth) of the unit's input banks (hw/datapath/regfile.py; None, the
    default: none), LUT-RAM the producer writes before the items that read them through the
    port `bank_write` {en, addr, data[banks]} (word k of data at addr of bank k); the
    inputs they hold are `banked_inputs` {field: (bank, address)}, set by the subclass
    (hw.taskspace.control_step's per-link words), which are then neither latched at accept nor
    read from i.payload (needs a RAM register file)."""

    def __init__(self, spec, n_links, in_fields, out_fields, lanes=1, overlap=True,
                 allocate=False, regfile="ff", lane_priority=None, read_ports=None,
                 input_banks=None):
        self.spec = spec
        self.n_links = n_links
        self.in_fields = list(in_fields)
        self.out_fields = list(out_fields)
        # lanes: an int (full lanes) or (full lanes, constant lanes); see hw.datapath.mac.
        self.full_lanes, self.const_lanes = (lanes, 0) if isinstance(lanes, int) else lanes
        self.lanes = self.full_lanes + self.const_lanes
        missing = [x for x in spec.inputs if x not in self.in_fields]
        if missing:
            raise ValueError(f"{spec.name}: inputs {missing} not in the input stream")
        if regfile not in REGFILES + (AUTO,):
            raise ValueError(f"{spec.name}: register file {regfile!r} (one of "
                             f"{REGFILES + (AUTO,)})")
        if read_ports is not None and regfile != "ram":
            raise ValueError(f"{spec.name}: read_ports limits the RAM register file's banks")
        options = dict(lanes=self.lanes, full=self.full_lanes, allocate=allocate,
                       lane_priority=lane_priority, read_ports=read_ports)
        if regfile == AUTO:
            regfile = choose_regfile(spec, overlap, **options)
        self.regfile = regfile
        self.read_ports = read_ports
        self.sched, self.overlap = plan_schedule(spec, regfile, overlap, **options)
        # the inputs in input banks (a subclass sets it; class docstring)
        self.banked_inputs = {}
        self.out_widths = {f: spec.outputs[f].width for f in self.out_fields
                           if f in spec.outputs}
        ports = {"i": In(stream.Signature(payload_layout(self.in_fields))),
                 "o": Out(stream.Signature(payload_layout(self.out_fields, self.out_widths))),
                 "busy": Out(1)}
        if input_banks is not None:
            if regfile not in ("ram", BY_LINK):
                raise ValueError(f"{spec.name}: input banks need a RAM register file")
            ports["bank_write"] = In(bank_write_layout(*input_banks))
        super().__init__(ports)
        self._control_state()

    def _control_state(self):
        """The issue / drain / capture control registers (not ports; made here so that
        sim/formal.py's k-induction can tie its reference to them; elaborate drives them):
        run (an item is issuing), count (its slots still to issue), drain (write-back cycles
        left), pending (results complete, waiting for the output register), meta / held (the
        issuing item's meta and pass-through copy) and d_meta / d_held (the draining item's:
        the same registers unless the unit overlaps)."""
        self.run, self.pending = Signal(name="run"), Signal(name="pending")
        self.count = Signal(range(max(self.sched.lengths) + 1), name="count")
        self.drain = Signal(range(LAT_SLOTS + 1), name="drain")
        self.meta = Signal(META, name="meta")
        self.held = Signal(payload_layout(self.in_fields), name="held")
        through = [f for f in self.out_fields if f not in self.spec.outputs]
        if self.overlap:
            self.d_meta = Signal(META, name="d_meta")
            self.d_held = Signal(payload_layout(through), name="d_held")
        else:
            self.d_meta, self.d_held = self.meta, self.held

    def _latched_inputs(self):
        """The inputs written into their registers at accept (all but banked_inputs)."""
        return [f for f in self.spec.inputs if f not in self.banked_inputs]

    @property
    def cycles_per_link(self):
        """Cycles between accepting an item and the next one back to back, per program
        (`cycles_per_link`)."""
        return cycles_per_link(self.sched, self.overlap)

    def elaborate(self, platform):
        exposed = sorted(f for f in self.banked_inputs if f in self.out_fields)
        if exposed:         # the capture copies every output from a register in one cycle
            raise ValueError(f"{self.spec.name}: outputs {exposed} cannot live in input banks")
        m = Module()
        sch = self.sched
        index = {r: k for k, r in enumerate(sch.registers)}
        reg_bits = max(1, (len(sch.registers) - 1).bit_length())
        # one item at a time: which reads meet a write-back is fixed by the schedule
        plan = (regfile.RegisterPlan.of(sch, self.lanes, static_bypass=not self.overlap,
                                        read_ports=self.read_ports,
                                        in_order=self.regfile == BY_LINK,
                                        input_banks={index[f]: at for f, at
                                                     in self.banked_inputs.items()})
                if self.regfile in ("ram", BY_LINK) else None)
        roms, starts, prog_of_link = self._microcode(m, plan, reg_bits)
        regs = self._registers(plan, index)
        lanes = self._mac_lanes(m, plan, reg_bits)
        ctl = self._control(m, roms, starts, prog_of_link)
        self._capture(m, ctl, regs, index)
        self._accept(m, ctl, regs, index, prog_of_link)
        self._datapath(m, ctl, roms, lanes, regs, plan, reg_bits)
        return m

    def _microcode(self, m, plan, reg_bits):
        """One ROM per lane: program k occupies [start[k], start[k] + lengths[k]) in every
        lane's ROM. -> (read ports, program starts, program of each link)."""
        sch = self.sched
        ilay = instr_layout(reg_bits, sch.sat_widths, plan)
        starts, total = [], 0
        for n in sch.lengths:
            starts.append(total)
            total += n
        prog_of_link = [0] * (1 << LINK_BITS)
        for k, link in enumerate(self.spec.link_order):
            prog_of_link[link] = k
        zero = asdict(IDLE)
        if plan is not None:
            zero.update(plan.fields(None, 0, self.lanes))

        def word(ins, lane, where):
            if plan is None:
                return asdict(ins) if ins else zero
            # an idle word too may address its lane's bank (shared read ports)
            return {**(asdict(ins) if ins else zero), **plan.fields(ins, lane, self.lanes, where)}
        roms = []
        for lane in range(self.lanes + len(sch.recip_formats)):
            init = [word(ins, lane, (k, slot)) for k, prog in enumerate(sch.slots)
                    for slot, ins in enumerate(prog[lane])]
            rom = memory.Memory(shape=ilay, depth=max(1, total), init=init or [zero])
            m.submodules[f"rom{lane}"] = rom
            roms.append(rom.read_port())
        return roms, starts, prog_of_link

    def _registers(self, plan, index):
        """{register index: flip-flop}: every register (regfile "ff"), or the inputs and a
        copy of the outputs (the RAM file keeps the rest)."""
        sch, spec = self.sched, self.spec
        captured = {index[f"{f}@{b}"] for f in self.out_fields if f in sch.banked
                    for b in (0, 1)} | {index[f] for f in self.out_fields
                                        if f in spec.outputs and f not in sch.banked}
        kept = (range(len(sch.registers)) if plan is None else
                sorted(set(plan.in_ff) | captured))
        # an input register is as wide as its stream word (WORD): the operand multiplexers
        # over the inputs carry no sign copies
        inputs = {index[f] for f in spec.inputs}
        return {k: Signal(signed(WORD if k in inputs else sch.width),
                          name=f"r_{sch.registers[k]}") for k in kept}

    def _mac_lanes(self, m, plan, reg_bits):
        """The MAC lanes (full ones first, then constant ones) and the reciprocal lanes, one
        per operand format."""
        sch, spec = self.sched, self.spec
        has_vr = any(t.kind == "vr" for p in spec.programs for s in p.stmts for t in s.terms)
        # A lane's result tag: the destination register's index, then (RAM file) its address
        # in the lane's bank, which the bank's write port takes as is.
        tag_bits = reg_bits + (plan.loc_bits if plan is not None else 0)
        lanes = []
        for lane in range(self.lanes):
            mac = MacLane(acc_width=sch.acc_width, tag_bits=tag_bits,
                          const_only=lane >= self.full_lanes, width=sch.width,
                          sat_widths=sch.sat_widths, reciprocals=has_vr,
                          shift_range=(sch.shift_ranges or {}).get(lane))
            m.submodules[f"mac{lane}"] = mac
            lanes.append(mac)
        for k, src in enumerate(sch.recip_formats):
            rl = ReciprocalLane(src, sch.width, tag_bits)
            m.submodules[f"recip{k}"] = rl
            lanes.append(rl)
        return lanes

    def _control(self, m, roms, starts, prog_of_link) -> _Control:
        """Issue, drain and the output register. An item is first issuing (`count` slots
        left), then draining (`drain` cycles until its last write-back has landed), then
        pending capture. With `overlap` the next item is accepted while the current one drains
        (module docstring)."""
        sch = self.sched
        overlap = self.overlap
        total = sum(sch.lengths)
        pc = Signal(range(max(2, total + 1)))
        run, count, drain, pending = self.run, self.count, self.drain, self.pending
        meta = self.meta
        saturated = Signal()
        pivot = Signal()                        # a reciprocal lane saw an operand <= 0
        held = self.held                        # pass-through copy of the item
        through = [f for f in self.out_fields if f not in self.spec.outputs]
        d_meta, d_held = self.d_meta, self.d_held
        start_of = Array(Const(starts[prog_of_link[l]], pc.shape()) for l in range(1 << LINK_BITS))
        bank_of = Array(Const(prog_of_link[l] % 2, 1) for l in range(1 << LINK_BITS))
        length_of = Array(Const(sch.lengths[prog_of_link[l]], count.shape())
                          for l in range(1 << LINK_BITS))
        issuing = Signal()
        out_valid = Signal()
        out_payload = Signal(payload_layout(self.out_fields, self.out_widths))
        m.d.comb += [self.o.valid.eq(out_valid), self.o.payload.eq(out_payload)]
        with m.If(self.o.ready):
            m.d.sync += out_valid.eq(0)
        out_free = ~out_valid | self.o.ready
        can_capture = pending & out_free
        idle = ~run & (drain == 0) & ~pending
        accept_ok = idle | (~run & can_capture)
        if overlap:
            # The next item may be accepted while this one drains if it issues for longer than
            # the drain left (so its own drain starts after this item's capture) and the output
            # register is free now (nothing else fills it, so that capture cannot stall).
            accept_ok = accept_ok | (~run & (drain != 0) & out_free
                                     & (length_of[self.i.payload.meta.link] > drain))
        m.d.comb += [self.i.ready.eq(accept_ok),
                     self.busy.eq(run | (drain != 0) | pending | out_valid)]

        # The first slot of an item is read from the ROM in the cycle it is accepted (address
        # straight from the incoming link), so its operands are fetched the next cycle, when
        # the item's inputs and the carried state are in the registers.
        accepting = self.i.valid & self.i.ready
        link_in = self.i.payload.meta.link
        for rp in roms:
            m.d.comb += [rp.addr.eq(Mux(accepting, start_of[link_in], pc)), rp.en.eq(1)]
        issued = Signal()               # the ROM data this cycle belongs to an issued slot
        m.d.sync += issued.eq(issuing)

        m.d.comb += issuing.eq(run | (accepting & (length_of[link_in] != 0)))
        with m.If(run):
            m.d.sync += [pc.eq(pc + 1), count.eq(count - 1)]
            with m.If(count == 1):              # last slot: drain starts
                m.d.sync += [run.eq(0), drain.eq(LAT_SLOTS)]
                if overlap:
                    m.d.sync += d_meta.eq(meta)
                    for f in through:
                        m.d.sync += getattr(d_held, f).eq(getattr(held, f))
        with m.If(drain != 0):
            m.d.sync += drain.eq(drain - 1)
            with m.If(drain == 1):              # last write-back lands this cycle
                m.d.sync += pending.eq(1)
        return _Control(pc, start_of, bank_of, length_of, accepting, link_in, issued,
                        out_valid, out_payload, can_capture, saturated, pivot, through)

    def _capture(self, m, ctl, regs, index):
        """Capture: results -> output register (carried state stays in its bank)."""
        sch, spec, d_meta = self.sched, self.spec, self.d_meta
        out_payload = ctl.out_payload
        with m.If(ctl.can_capture):
            m.d.sync += [ctl.out_valid.eq(1), self.pending.eq(0), ctl.saturated.eq(0),
                         ctl.pivot.eq(0), out_payload.meta.eq(d_meta),
                         out_payload.meta.flags.eq(d_meta.flags
                                                   | Mux(ctl.saturated, FLAG_OVERFLOW, 0)
                                                   | Mux(ctl.pivot, FLAG_PIVOT, 0))]
            for f in self.out_fields:
                if f in sch.banked:         # the bank of the captured item's program
                    src = Mux(ctl.bank_of[d_meta.link], regs[index[f"{f}@1"]],
                              regs[index[f"{f}@0"]])
                elif f in spec.outputs:
                    src = regs[index[f]]
                else:
                    src = getattr(self.d_held, f)
                m.d.sync += getattr(out_payload, f).eq(src)

    def _accept(self, m, ctl, regs, index, prog_of_link):
        """Accept: the item's meta, pass-through copy and input registers; its program
        starts (a one-slot program drains at once)."""
        spec, link_in = self.spec, ctl.link_in
        with m.If(ctl.accepting):
            m.d.sync += [self.meta.eq(self.i.payload.meta), self.held.eq(self.i.payload),
                         ctl.pc.eq(ctl.start_of[link_in] + 1),
                         self.count.eq(ctl.length_of[link_in] - 1)]
            if spec.program_inputs:             # each item writes its program's inputs only
                for f in self._latched_inputs():    # (an enable per input: one source each)
                    writes = Array(Const(f in spec.program_inputs[prog_of_link[link]]
                                         and link in spec.link_order, 1)
                                   for link in range(1 << LINK_BITS))
                    with m.If(writes[link_in]):
                        m.d.sync += regs[index[f]].eq(getattr(self.i.payload, f))
            else:
                for f in self._latched_inputs():
                    m.d.sync += regs[index[f]].eq(getattr(self.i.payload, f))
            with m.If(ctl.length_of[link_in] > 1):
                m.d.sync += self.run.eq(1)
            with m.Else():                      # at most one slot, issued now: drain
                m.d.sync += [self.run.eq(0), self.drain.eq(LAT_SLOTS)]
                if self.overlap:                # (the drain registers are free: drain was 0)
                    m.d.sync += self.d_meta.eq(self.i.payload.meta)
                    for f in ctl.through:
                        m.d.sync += getattr(self.d_held, f).eq(getattr(self.i.payload, f))

    def _datapath(self, m, ctl, roms, lanes, regs, plan, reg_bits):
        """Operand fetch -> lanes; write-back from lanes. A register being written back this
        cycle is read from the lane's result (bypass), so a dependent statement issues
        READ_SLOTS after its producer. The path is saturation -> mux -> operand register:
        no multiplier on it."""
        sch = self.sched
        # for tests: (bank, port, read port) and (port, microcode word) of a RAM file, the
        # lanes and the plan
        self.bank_probes, self.operand_probes = [], []
        self.lane_units, self.plan = lanes, plan
        operand = (self._ff_operands(regs, lanes) if plan is None else
                   regfile.build(m, plan, sch.width, lanes, regs, self.bank_probes,
                                 self.operand_probes, [rp.data for rp in roms],
                                 self._input_writes()))
        for lane, (rp, mac) in enumerate(zip(roms, lanes)):
            ins = rp.data
            op = mac.op.payload
            tag = ins.dst if plan is None else Cat(ins.dst, ins.dst_loc)
            m.d.comb += [mac.op.valid.eq(ctl.issued & ins.valid), op.dst.eq(tag)]
            if lane < self.lanes:
                m.d.comb += [
                    op.a.eq(Mux(ins.a_imm, ins.imm, operand(lane, "a", ins))),
                    op.b.eq(Mux(ins.b_mode == B_REG, operand(lane, "b", ins),
                                Mux(ins.b_mode == B_IMM, ins.imm, 1))),
                    op.neg.eq(ins.neg), op.shl.eq(ins.shl), op.first.eq(ins.first),
                    op.last.eq(ins.last), op.shift.eq(ins.shift), op.sat.eq(ins.sat),
                    op.recip.eq(ins.recip),
                ]
            else:
                # the operand onto the lane's binary point (its format holds every source)
                m.d.comb += op.a.eq(operand(lane, "a", ins) << ins.shl)
                with m.If(mac.result.valid & mac.result.payload.pivot):
                    m.d.sync += ctl.pivot.eq(1)
            with m.If(mac.result.valid & mac.result.payload.saturated):
                m.d.sync += ctl.saturated.eq(1)
        # flip-flop registers written by lanes (every one, or the outputs' copies)
        for k, ls in sch.writers.items():
            if k not in regs:
                continue
            for lane in ls:
                res = lanes[lane].result
                with m.If(res.valid & (res.payload.dst[:reg_bits] == k)):
                    m.d.sync += regs[k].eq(res.payload.value)

    def _input_writes(self):
        """{input bank: (en, addr, data)}: bank_write's word of each bank."""
        if not self.banked_inputs:
            return {}
        bw = self.bank_write
        return {k: (bw.en, bw.addr, bw.data[k]) for k in range(len(bw.data))}

    def _ff_operands(self, regs, lanes):
        """Operand reads of the flip-flop register file (regfile "ff"): a multiplexer over
        every register per port, and the bypass from every lane."""
        regs_arr = Array(regs[k] for k in range(len(regs)))

        def operand(lane, name, ins):
            addr = getattr(ins, name)
            value = regs_arr[addr]
            for mac in lanes:
                res = mac.result
                value = Mux(res.valid & (res.payload.dst == addr), res.payload.value, value)
            return value
        return operand
