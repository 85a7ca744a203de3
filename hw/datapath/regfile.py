"""Register file of the program units (hw/datapath/engine.py): LUT-RAM banks, one per lane.

A program unit's lanes read two operands each per cycle and write at most one result each, so
a register file of flip-flops needs a read multiplexer over every register per operand: in the
task-space unit (478 registers of 48 bits, 18 operand ports) that multiplexer was most of the
accelerator's LUTs (docs/RESULTS.md). Here instead:

    bank w (one per lane w)   every register lane w writes, in a distributed RAM with lane
                              w's write port and asynchronous read ports: one per operand
                              port that ever reads the bank (copies), or a few shared by all
                              of them (shared read ports, below). A register has one writer
                              lane (the scheduler's single_writer rule), or, in a unit whose
                              items run its programs in order (the dataflow units' links:
                              register-file kind "ram_by_link", RegisterPlan.of(in_order=
                              True)), it may have several and lives in each of their banks:
                              the schedule says which write each read meets
                              (`read_sources`), so the microcode names that bank
    flip-flops                the inputs (written at accept, all in one cycle), never written
                              by a lane; and a copy of every output, written with its bank,
                              read only by the capture (all outputs in one cycle)
    input banks               inputs the producer writes before the item, one word of each
                              bank per cycle (`InputBank`; the task-space unit's per-link
                              words, a bank per pose word and one for dq, a link per address,
                              written while the poses are gathered): a LUT-RAM copy per
                              operand port that reads the bank, so they need no scheduling
                              rule, and the ports' multiplexers span a bank instead of each
                              of its words

Operand port p (lane, "a" | "b") reads its microcode's `<p>_sel` group (the flip-flops or one
of the banks it ever reads, numbered per port) at `<p>_loc` (the address in the bank, or the
position among the flip-flop registers the port reads): the multiplexers span only what the
port reads. A bank's read takes its lane's result being written in the same cycle (bypass), as
the flip-flop file did, so every cycle of the schedule is unchanged. A lane's result carries
its bank address (microcode `dst_loc`) to the bank's write port.

Copies (`read_ports=None`): each (bank, reading port) read port is a copy of the bank in
LUT-RAM (yosys replicates a quad-port RAM32M / RAM64M per three read ports), all written in
the same cycle: the paper's separate J^T copy, generalised, so any two reads of one bank
happen in one cycle. Shared read ports (`read_ports=k`, the scheduler then reads at most k
distinct registers of a bank per slot; the task-space unit's k = 3, one RAM32M / RAM64M set,
whose LUTs are themselves copies written in one pass): `share_read_ports` gives each slot's
bank reads distinct ports, the group `BankPort(w, r)` is what an operand port selects, and
the address of port r of bank w is the field `rd<r>_loc` of lane w's own microcode word in
that slot (idle words too), so no address is multiplexed in the RTL. Shared ports need the
static bypass (below). The banks carry ram_style "distributed": without it yosys mapped some
of them to flip-flops.

Timing: microcode register -> RAM read (LUT, MUXF) -> bypass and group multiplexers -> the
lane's operand register. `RegisterPlan` is plain Python (tests/test_regfile.py).

Static bypass (`RegisterPlan.of(..., static_bypass=True)`, for a unit that runs one item at
a time): which reads meet their register's write-back is then known from the schedule, so the
bypass is a group of its own, "lane w's result" (`Bypass(w)`), chosen by `<p>_sel` like a
bank, instead of an address comparator and a 2:1 multiplexer per bank and port; and a port
that only ever takes a lane's result from the write-back needs no copy of its bank. A unit
that overlaps items keeps the comparators: there the next item's reads may meet the previous
item's write-back, at a cycle that depends on when the next item came.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from amaranth.hdl import Array, Const, Mux, Signal, signed, unsigned
from amaranth.lib import memory

from hw.datapath.schedule import B_REG, READ_SLOTS, RECIP_READ_SLOTS

FF = "ff"                     # the flip-flop group of a port (inputs)
# The microcode fields a RAM register file adds to each word, the one place they are named:
# each operand's group (FF or a lane's bank) and address in it, the result's bank address.
PLAN_FIELDS = ("a_sel", "a_loc", "b_sel", "b_loc", "dst_loc")


class Bypass(NamedTuple):
    """The operand group "lane `lane`'s result, being written back this cycle" (static
    bypass: module docstring)."""
    lane: int


@dataclass(frozen=True, order=True)
class InputBank:
    """The operand group "input bank `bank`" (module docstring): its address is the port's
    `<p>_loc`, the input's place in the bank (RegisterPlan.of's input_banks). A dataclass,
    not a NamedTuple: it must not compare equal to Bypass(bank)."""
    bank: int


class BankPort(NamedTuple):
    """The operand group "read port `port` of lane `lane`'s bank" (shared read ports: module
    docstring); its address is that lane's microcode field `rd<port>_loc`."""
    lane: int
    port: int


def read_address_field(port: int) -> str:
    """The microcode field of a bank's shared read port `port` (in its writer lane's word)."""
    return f"rd{port}_loc"


def _group_order(group):
    """FF first, then the banks (or their shared ports) by lane, then the bypasses by lane,
    then the input banks (the `<port>_sel` order)."""
    if group == FF:
        return (0, 0, 0)
    if isinstance(group, Bypass):
        return (2, group.lane, 0)
    if isinstance(group, InputBank):
        return (3, group.bank, 0)
    return (1, group.lane, group.port) if isinstance(group, BankPort) else (1, group, 0)


def _bits(n: int) -> int:
    return max(1, (max(1, n) - 1).bit_length())


@dataclass
class RegisterPlan:
    """Where each register lives and what each operand port reads (from a Schedule).

    banks: lane -> register indices it writes (its RAM, in address order); in_ff: register
    indices held in flip-flops (inputs); groups: port -> its groups (FF, lanes' banks or
    their shared ports `BankPort`, lanes' results `Bypass`: the order `<port>_sel` counts);
    ff_read: port -> the flip-flop registers it reads (the order `<port>_loc` counts for
    FF); loc: (register, lane) -> its address in that lane's bank; bypass: the reads that
    take their lane's result off the write-back, {(program, lane, slot, "a" | "b")}, with
    static_bypass (else empty: every bank read compares addresses with its lane's result);
    read_ports: shared read ports per bank (None: a copy per reading port), with port_of
    {(program, lane, slot, "a" | "b"): the bank read port that read takes} and addresses
    {(program, slot, bank): [the address of each of its read ports then]}; source: every
    read's writer lane (`read_sources`, None for an input); input_banks: input register ->
    (input bank, address) for the inputs that live in input banks, not in flip-flops."""
    banks: dict
    in_ff: list
    groups: dict
    ff_read: dict
    loc: dict
    sel_bits: int = 1
    loc_bits: int = 1
    bypass: set = field(default_factory=set)
    static_bypass: bool = False
    read_ports: int | None = None
    port_of: dict = field(default_factory=dict)
    addresses: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    input_banks: dict = field(default_factory=dict)

    @classmethod
    def of(cls, sched, mac_lanes: int, static_bypass: bool = False, read_ports=None,
           in_order: bool = False, input_banks=None):
        """The plan of `sched` for `mac_lanes` MAC lanes (then its reciprocal lanes).
        static_bypass: only for a unit that runs one item at a time (no other item's
        write-back in flight while a program issues). read_ports: shared read ports per bank
        (the schedule's own read_ports limit; needs static_bypass). in_order: the unit's items
        run its programs in index order, cyclically (`read_sources`: a register may then have
        several writer lanes; without, the schedule must be made with single_writer).
        input_banks: {input register: (input bank, address)}, the inputs that live in input
        banks (module docstring; the unit writes them, not the plan)."""
        input_banks = dict(input_banks or {})
        written = [r for r in input_banks if sched.writers.get(r)]
        if written:
            raise ValueError(f"registers {[sched.registers[r] for r in written]} are written "
                             "by lanes: only inputs live in input banks")
        if read_ports is not None and not static_bypass:
            raise ValueError("shared bank read ports need the static bypass")
        n_lanes = mac_lanes + len(sched.recip_formats)
        source = read_sources(sched, mac_lanes, in_order)
        writers = {r: sched.writers.get(r, ()) for r in range(len(sched.registers))}
        banks = {w: [r for r in range(len(sched.registers)) if w in writers[r]]
                 for w in range(n_lanes)}
        loc = {(r, w): k for w in banks for k, r in enumerate(banks[w])}
        in_ff = [r for r in range(len(sched.registers))
                 if not writers[r] and r not in input_banks]
        bypass = bypass_reads(sched, mac_lanes, source) if static_bypass else set()
        port_of, addresses = ({}, {}) if read_ports is None else share_read_ports(
            sched, mac_lanes, source, loc, bypass, read_ports)
        reads = {}
        for key, reg in all_reads(sched, mac_lanes):
            group = (InputBank(input_banks[reg][0]) if reg in input_banks
                     else _group(source[key], key in bypass, port_of.get(key)))
            reads.setdefault(key[1:4:2], {}).setdefault(group, set()).add(reg)
        groups, ff_read = {}, {}
        for port, by_group in sorted(reads.items()):
            groups[port] = sorted(by_group, key=_group_order)
            ff_read[port] = sorted(by_group.get(FF, ()))
        sel_bits = _bits(max((len(g) for g in groups.values()), default=1))
        loc_bits = _bits(max([len(b) for b in banks.values()]
                             + [len(f) for f in ff_read.values()]
                             + [a + 1 for _, a in input_banks.values()] + [1]))
        return cls(banks=banks, in_ff=in_ff, groups=groups, ff_read=ff_read, loc=loc,
                   sel_bits=sel_bits, loc_bits=loc_bits, bypass=bypass,
                   static_bypass=static_bypass, read_ports=read_ports, port_of=port_of,
                   addresses=addresses, source=source, input_banks=input_banks)

    @property
    def field_names(self) -> tuple:
        """PLAN_FIELDS, then (shared read ports) each read port's address field."""
        return PLAN_FIELDS + tuple(read_address_field(r) for r in range(self.read_ports or 0))

    def field_shapes(self) -> dict:
        """{field_names name: its unsigned shape} (hw.datapath.engine.instr_layout)."""
        return {name: unsigned(self.sel_bits if name.endswith("_sel") else self.loc_bits)
                for name in self.field_names}

    def fields(self, ins, lane: int, mac_lanes: int, where=None) -> dict:
        """The PLAN_FIELDS of `ins` on `lane` (None: an idle word, all 0): a_sel, a_loc, b_sel,
        b_loc, and dst_loc, the address its result is written at in the lane's bank. where:
        (program, slot) of the word (needed unless the word is idle); with shared read ports the
        word of lane w also addresses lane w's bank's read ports in that slot (an idle word
        too)."""
        out = dict.fromkeys(self.field_names, 0)
        if where is not None:
            for r, address in enumerate(self.addresses.get((*where, lane), ())):
                out[read_address_field(r)] = address
        if ins is None:
            return out
        if where is None:
            raise ValueError("a plan needs each word's (program, slot)")
        out["dst_loc"] = self.loc.get((ins.dst, lane), 0) if ins.last else 0
        for (l, name), reg in _reads(ins, lane, mac_lanes):
            key = (where[0], lane, where[1], name)
            writer = self.source[key]
            if reg in self.input_banks:
                bank, address = self.input_banks[reg]
                out[f"{name}_sel"] = self.groups[(l, name)].index(InputBank(bank))
                out[f"{name}_loc"] = address
                continue
            group = _group(writer, key in self.bypass, self.port_of.get(key))
            out[f"{name}_sel"] = self.groups[(l, name)].index(group)
            out[f"{name}_loc"] = (self.ff_read[(l, name)].index(reg) if group == FF
                                  else self.loc[(reg, writer)] if isinstance(group, int)
                                  else 0)
        return out

    def __post_init__(self):
        self.ff_set = set(self.in_ff)
        # the registers with one writer lane: reg -> that lane
        written = {}
        for w, regs in self.banks.items():
            for r in regs:
                written.setdefault(r, []).append(w)
        self.writer_of = {r: ws[0] for r, ws in written.items() if len(ws) == 1}


def _group(writer, bypassed, read_port=None):
    """The operand group of a read of a register written by lane `writer` (None: an input),
    taken from the write-back or (shared read ports) through bank read port `read_port`."""
    if writer is None:
        return FF
    if bypassed:
        return Bypass(writer)
    return writer if read_port is None else BankPort(writer, read_port)


def share_read_ports(sched, mac_lanes, source, loc, bypass, read_ports):
    """(port_of, addresses) of RegisterPlan: in every slot each bank's distinct registers
    read (not from the write-back) get distinct read ports, chosen so that an operand port's
    multiplexer spans few of the bank's ports: first a register goes to the free port most
    of its readers already take from that bank, then `_fewer_port_groups` revisits each
    slot. Raises ValueError where a slot reads more registers of one bank than it has ports
    (a schedule made without that read_ports)."""
    wanted = {}                 # (program, slot, bank) -> register -> its reads (keys)
    for key, reg in all_reads(sched, mac_lanes):
        if source[key] is not None and key not in bypass:
            place = (key[0], key[2], source[key])
            wanted.setdefault(place, {}).setdefault(reg, []).append(key)
    chosen, taken = {}, {}      # place -> {register: port}; (operand port, bank) -> ports
    for place, regs in sorted(wanted.items()):
        k, slot, bank = place
        if len(regs) > read_ports:
            raise ValueError(f"program {k} slot {slot} reads {len(regs)} registers of bank "
                             f"{bank}: more than its {read_ports} read ports")
        free, chosen[place] = list(range(read_ports)), {}
        for reg, keys in sorted(regs.items(), key=lambda x: (-len(x[1]), x[0])):
            ports = [key[1:4:2] for key in keys]
            best = max(free, key=lambda r: (sum(r in taken.get((p, bank), ())
                                                for p in ports), -r))
            free.remove(best)
            chosen[place][reg] = best
            for p in ports:
                taken.setdefault((p, bank), set()).add(best)
    _fewer_port_groups(wanted, chosen, read_ports)
    port_of, addresses = {}, {}
    for place, regs in chosen.items():
        address = [0] * read_ports
        for reg, port in regs.items():
            address[port] = loc[(reg, place[2])]
            for key in wanted[place][reg]:
                port_of[key] = port
        addresses[place] = address
    return port_of, addresses


def _fewer_port_groups(wanted, chosen, read_ports):
    """Local search on share_read_ports' choice (in place): each slot's bank in turn takes
    the assignment of its registers to distinct read ports that adds the fewest (operand
    port, bank, read port) pairs no other slot uses, the operand ports' groups (ties keep
    it), until a whole pass changes nothing. On the Panda's task-space unit: 398 -> 377
    groups."""
    from itertools import permutations
    use = {}                    # (operand port, bank, read port) -> reads through it

    def count(place, assignment, d):
        for reg, port in assignment.items():
            for key in wanted[place][reg]:
                g = (key[1:4:2], place[2], port)
                use[g] = use.get(g, 0) + d
    for place, assignment in chosen.items():
        count(place, assignment, 1)
    changed = True
    while changed:
        changed = False
        for place in sorted(chosen):
            regs = sorted(chosen[place])
            count(place, chosen[place], -1)

            def new_groups(ports):
                return len({(key[1:4:2], place[2], port) for reg, port in zip(regs, ports)
                            for key in wanted[place][reg]
                            if not use.get((key[1:4:2], place[2], port))})
            now = tuple(chosen[place][r] for r in regs)
            best = min(permutations(range(read_ports), len(regs)),
                       key=lambda ports: (new_groups(ports), ports != now))
            if best != now:
                chosen[place], changed = dict(zip(regs, best)), True
            count(place, chosen[place], 1)


def _write_cycles(sched, mac_lanes, program):
    """{register: [(cycle, lane)]} of `program`: when each lane's result writes it (cycles
    from the program's first slot; hw/datapath/schedule.py's timing: a statement whose last
    term is in slot f is written in cycle f + READ_SLOTS + 1 by a MAC lane, f +
    RECIP_READ_SLOTS + 1 by a reciprocal lane)."""
    out = {}
    for lane, slots in enumerate(sched.slots[program]):
        recip = lane >= mac_lanes
        for f, ins in enumerate(slots):
            if ins is not None and (recip or ins.last):
                cycle = f + (RECIP_READ_SLOTS if recip else READ_SLOTS) + 1
                out.setdefault(ins.dst, []).append((cycle, lane))
    return out


def read_sources(sched, mac_lanes, in_order=False) -> dict:
    """{(program, lane, slot, "a" | "b"): the lane whose result that read takes, None for an
    input}: the register's one writer lane or, for a register several lanes write (a schedule
    made without single_writer; only with in_order: programs run in index order, cyclically,
    as a dataflow unit's links do), the lane of the write the read meets, as the flip-flop
    file would deliver it: the last one of its own program landing no later than the read's
    fetch (slot + 1, a write in that very cycle being bypassed), else the last write of the
    nearest program before it. That register then lives in each writer lane's bank, and
    each read knows from the schedule which bank holds its value."""
    writes = [_write_cycles(sched, mac_lanes, k) for k in range(len(sched.slots))]
    out = {}
    for key, reg in all_reads(sched, mac_lanes):
        lanes = sched.writers.get(reg, ())
        if len(lanes) <= 1:
            out[key] = lanes[0] if lanes else None
            continue
        if not in_order:
            raise ValueError(f"register {sched.registers[reg]} has writers {lanes}: one bank "
                             "per register needs single_writer, or programs run in order")
        k, fetch = key[0], key[2] + 1
        mine = [w for w in writes[k].get(reg, ()) if w[0] <= fetch]
        if not mine:
            back = (writes[(k - d) % len(writes)].get(reg) for d in range(1, len(writes) + 1))
            mine = next(w for w in back if w)
        out[key] = max(mine)[1]
    return out


def bypass_reads(sched, mac_lanes, source=None) -> set:
    """{(program, lane, slot, "a" | "b")}: the operand reads of `sched` whose register is being
    written back by the lane it is read from (`source`, default `read_sources`) in the cycle
    the read fetches it (slot + 1; `_write_cycles`)."""
    source = read_sources(sched, mac_lanes) if source is None else source
    out = set()
    for k in range(len(sched.slots)):
        written = {(lane, cycle): reg for reg, ws in _write_cycles(sched, mac_lanes, k).items()
                   for cycle, lane in ws}
        for key, reg in all_reads(sched, mac_lanes, programs=[k]):
            w = source[key]
            if w is not None and written.get((w, key[2] + 1)) == reg:
                out.add(key)
    return out


def registers_read(sched, program: int, mac_lanes: int) -> set:
    """The register indices `program` of `sched` reads (every operand port of every word)."""
    return {reg for _, reg in all_reads(sched, mac_lanes, programs=[program])}


def all_reads(sched, mac_lanes, programs=None):
    """Every operand read of `sched` (of `programs`, default all): ((program, lane, slot,
    "a" | "b"), register), the key RegisterPlan's bypass and port_of use."""
    for k in range(len(sched.slots)) if programs is None else programs:
        for lane, slots in enumerate(sched.slots[k]):
            for slot, ins in enumerate(slots):
                if ins is not None:
                    for (_, name), reg in _reads(ins, lane, mac_lanes):
                        yield (k, lane, slot, name), reg


def _reads(ins, lane, mac_lanes):
    """[((lane, "a" | "b"), register)] that microcode word `ins` on `lane` reads."""
    if lane >= mac_lanes:                       # a reciprocal lane reads a
        return [((lane, "a"), ins.a)]
    out = [] if ins.a_imm else [((lane, "a"), ins.a)]
    if ins.b_mode == B_REG:
        out.append(((lane, "b"), ins.b))
    return out


def _bank_address(tag, loc_bits):
    """The bank address in a lane result's tag (its top loc_bits bits)."""
    return tag[len(tag) - loc_bits:]


def build(m, plan: RegisterPlan, width: int, lanes, inputs: dict, probes=None,
          operand_probes=None, words=None, input_writes=None):
    """The banks and their ports in module m. lanes: the lane components (MAC, then
    reciprocal; each has a `result` stream {value, dst}, dst the tag the engine gave the op:
    the register's index in its low reg_bits, its address in the bank (microcode dst_loc)
    above); inputs: register index -> its flip-flop Signal. Returns operand(lane, name, ins)
    -> the operand value in the cycle the microcode word `ins` (the lane's ROM data) is
    presented. probes: a list that gets (bank lane, operand port, read port) for every bank
    read port (tests watch them: two copies of one bank read in one cycle); operand_probes:
    one that gets (operand port, its microcode word) for every port (tests watch which group
    a read takes: the static bypass exactly when its lane writes the register back); words:
    every lane's microcode word (shared read ports: lane w's addresses bank w's ports; probes
    then get (bank lane, BankPort, read port)); input_writes: {input bank: (en, addr, data)},
    the write port of each input bank (plan.input_banks)."""
    mems, shared = {}, {}
    mems.update(_input_banks(m, plan, input_writes or {}))
    for w, regs in plan.banks.items():
        if not regs:
            continue
        # ram_style: yosys' memory_libmap otherwise maps some banks (measured: depths 9 to 39
        # with 17 or 18 read ports) to flip-flops and a read multiplexer per port, its cost
        # model preferring them to 6 quad-port LUT-RAM copies; those cost ~70k LUT more
        mem = memory.Memory(shape=signed(width), depth=len(regs), init=[],
                            attrs={"ram_style": "distributed"})
        m.submodules[f"bank{w}"] = mem
        res = lanes[w].result
        wp = mem.write_port()
        # the address comes with the result (no decoder from register index to address)
        m.d.comb += [wp.addr.eq(_bank_address(res.payload.dst, plan.loc_bits)),
                     wp.data.eq(res.payload.value), wp.en.eq(res.valid)]
        mems[w] = mem
        used = {g for gs in plan.groups.values() for g in gs
                if isinstance(g, BankPort) and g.lane == w}
        for group in sorted(used):
            rp = mem.read_port(domain="comb")
            m.d.comb += rp.addr.eq(getattr(words[w], read_address_field(group.port)))
            shared[group] = rp
            if probes is not None:
                probes.append((w, group, rp))

    def operand(lane, name, ins):
        port = (lane, name)
        sel, loc = getattr(ins, f"{name}_sel"), getattr(ins, f"{name}_loc")
        if operand_probes is not None:
            operand_probes.append((port, ins))
        values = []
        for group in plan.groups.get(port, []):
            if group == FF:
                regs = plan.ff_read[port]
                values.append(Array(inputs[r] for r in regs)[loc] if len(regs) > 1
                              else inputs[regs[0]])
                continue
            if isinstance(group, Bypass):   # the schedule says: written back this cycle
                values.append(lanes[group.lane].result.payload.value)
                continue
            if isinstance(group, BankPort):
                values.append(shared[group].data)
                continue
            rp = mems[group].read_port(domain="comb")     # a copy per reading port
            m.d.comb += rp.addr.eq(loc)
            if probes is not None:
                probes.append((group, port, rp))
            if plan.static_bypass or isinstance(group, InputBank):
                values.append(rp.data)
                continue
            res = lanes[group].result     # bypass: this bank's lane writing it this cycle
            hit = _bank_address(res.payload.dst, plan.loc_bits) == loc
            values.append(Mux(res.valid & hit, res.payload.value, rp.data))
        if not values:
            return Const(0, signed(width))
        out = Signal(signed(width), name=f"operand{lane}_{name}")
        m.d.comb += out.eq(Array(values)[sel] if len(values) > 1 else values[0])
        return out
    return operand


def _input_banks(m, plan, input_writes):
    """{InputBank: its Memory} in module m, each written through its input_writes entry
    (en, addr, data; data as wide as the bank's words). A bank spans every address its write
    port can give (the producer writes words no program reads from the bank too: a shallower
    bank would take them at a wrapped address)."""
    mems = {}
    for bank in sorted({bank for bank, _ in plan.input_banks.values()}):
        if bank not in input_writes:
            raise ValueError(f"input bank {bank} has no write port")
        en, addr, data = input_writes[bank]
        mem = memory.Memory(shape=signed(len(data)), depth=1 << len(addr), init=[],
                            attrs={"ram_style": "distributed"})
        m.submodules[f"input_bank{bank}"] = mem
        wp = mem.write_port()
        m.d.comb += [wp.addr.eq(addr), wp.data.eq(data), wp.en.eq(en)]
        mems[InputBank(bank)] = mem
    return mems
