"""AXI4-Lite slave serving the register map (hw/host/registers.py): the Zynq PS's view of the
accelerator's configuration, counters and status.

    regs = AxiLiteRegisters(register_map(robot))

Ports (`regs.<name>`; a register's port is its name in lower case, Register.port_name):
    axil          In  AxiLiteSignature(12, 32): awaddr awprot awvalid awready wdata wstrb wvalid
                      wready bresp bvalid bready araddr arprot arvalid arready rdata rresp rvalid
                      rready (the standard names; the top renames them s_axil_*)
    rw registers  Out their value (an array: ArrayLayout of its elements, signed where the
                  register is): threshold, damping, rate_limit, kn, kp, kv, factors, segment;
                  control Out FlexibleLayout of its rw fields (run, gate, trajectory,
                  gravity_free, law) at their register bits
    pulse fields  Out one-cycle pulses: soft_reset, clear_counters
    segment_commit Out one-cycle pulse: the last SEGMENT word was written; `segment` holds
                  every word in that cycle (take them then: the next SEGMENT write changes them)
    ro registers  In the datapath's values: steps (64 bits), cycles_last, cycles_max, updates,
                  skips (ArrayLayout per matrix group), dropped_frames, checksum_errors
    flags_set     In  STATUS sticky bits to set (bit k sets STATUS bit k: the result flags,
                  FRAME_ERROR; BUS_ERROR is also set by the slave itself)
    busy          In  STATUS.BUSY (read as is, not sticky)
Kept inside: ID, VERSION (constants), BUS_ERRORS (saturating counter of SLVERR / DECERR
responses, cleared by CLEAR_COUNTERS) and STATUS.BUS_ERROR.

Latency, cycles (clock edge at the end of each cycle; reads and writes are served in parallel,
each one at a time):

  read   c      arvalid & arready: araddr registered (arready falls)
         c+1    the word's value in this cycle -> rdata, rresp registered (STEPS_LO latches
                STEPS_HI); a write performed in the same cycle is not seen
         c+2    rvalid = 1, held with rdata / rresp until rready; arready returns the cycle after
                the R handshake
  write  a, w   AW and W handshakes, in any order or the same cycle; each ready falls once its
                channel is held
         e      e = max(a, w) + 1: the write is performed (the new value from e+1); pulses and
                commit registered
         e+1    bvalid = 1 with bresp, held until bready; soft_reset / clear_counters /
                segment_commit high in this cycle only; awready / wready return the cycle after
                the B handshake
So a response is offered exactly READ_LATENCY / WRITE_LATENCY cycles after its request's (last)
handshake, whatever the master does, and a new request of a kind is accepted the cycle after the
previous response of that kind was taken (one read every 3 cycles, one write every 3 cycles with
a master always ready; a read never waits for a write or the other way round). Responses are
never dropped or duplicated; bvalid / rvalid never depend on a ready.

A register with limits (KP, KV, KN, DAMPING: Register.limits) holds the written word saturated
to them, and the write sets STATUS.CONFIG_SAT when it was outside (the merged word: byte lanes
not written keep their bits first). Responses: OKAY; SLVERR for a write to a read-only register (nothing changes); DECERR for an
unmapped word (a read returns 0, a write changes nothing). A sticky bit set by the hardware in
the cycle a W1C write clears it stays set. WSTRB is honoured per byte lane (a pulse or w1c bit
counts only if its lane is written; a SEGMENT commit happens on any write to the last word);
awprot / arprot and the address's low two bits are ignored. The registers reset with the
domain's reset only (SOFT_RESET is an output; it resets nothing here).
"""
from dataclasses import dataclass

from amaranth.hdl import Cat, Const, Module, Mux, Signal, Value, signed, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from hw.host.registers import ADDR_BITS, DATA_BITS, WORD_BYTES, RegisterMap

READ_LATENCY = 2                # AR handshake cycle -> rvalid high
WRITE_LATENCY = 2               # later of the AW / W handshakes -> bvalid high
RESP_OKAY, RESP_SLVERR, RESP_DECERR = 0b00, 0b10, 0b11
BUS_ERROR_FIELD = "BUS_ERROR"   # STATUS field the slave sets on SLVERR / DECERR
CONFIG_SAT_FIELD = "CONFIG_SAT" # STATUS field the slave sets when it saturates a written word
BUS_ERROR_COUNTER = "BUS_ERRORS"  # the one register of source "slave"
CLEAR_FIELD = "CLEAR_COUNTERS"  # pulse field that also clears BUS_ERRORS


class AxiLiteSignature(wiring.Signature):
    """AXI4-Lite, from the master's side (the slave takes it flipped: In(AxiLiteSignature()))."""

    def __init__(self, addr_width=ADDR_BITS, data_width=DATA_BITS):
        self.addr_width, self.data_width = addr_width, data_width
        super().__init__({
            "awaddr": Out(addr_width), "awprot": Out(3), "awvalid": Out(1), "awready": In(1),
            "wdata": Out(data_width), "wstrb": Out(data_width // 8), "wvalid": Out(1),
            "wready": In(1),
            "bresp": In(2), "bvalid": In(1), "bready": Out(1),
            "araddr": Out(addr_width), "arprot": Out(3), "arvalid": Out(1), "arready": In(1),
            "rdata": In(data_width), "rresp": In(2), "rvalid": In(1), "rready": Out(1),
        })


def _shape(reg):
    return signed(reg.width) if reg.signed else unsigned(reg.width)


def _port_shape(reg):
    if reg.count > 1:
        return data.ArrayLayout(_shape(reg), reg.count)
    return _shape(reg)


def _limited_write(reg, store, merged, saturated):
    """The write of `merged` (the word with its unwritten byte lanes kept) into `store`: as is,
    or saturated to reg.limits with `saturated` high (-> STATUS.CONFIG_SAT)."""
    if reg.limits is None:
        return [("sync", store.eq(merged))]
    value = merged.as_signed() if reg.signed else merged
    lo, hi = (Const(v & ((1 << reg.width) - 1), reg.width) for v in reg.limits)
    below, above = value < reg.limits[0], value > reg.limits[1]
    return [("sync", store.eq(Mux(below, lo, Mux(above, hi, merged)))),
            ("comb", saturated.eq(below | above))]


def _stored(reg):
    """The fields of a bit-field rw register that hold a value (rw), not pulses."""
    return [f for f in reg.fields if reg.field_access(f) == "rw"]


@dataclass
class _Channels:
    """What AxiLiteRegisters' channel logic gives its decode: the held write and read
    addresses, WSTRB as a bit mask and the bits written, the write strobe, the responses
    and the read value the decode drives."""
    aw_addr: Signal
    ar_addr: Signal
    lanes: Signal
    wbits: Signal
    do_write: Signal
    wresp: Signal
    rresp: Signal
    rvalue: Signal


class AxiLiteRegisters(wiring.Component):
    """The AXI4-Lite slave of one register map (module docstring: ports, latency, refusals)."""

    def __init__(self, regmap: RegisterMap):
        self.regmap = regmap
        members = {"axil": In(AxiLiteSignature(ADDR_BITS, DATA_BITS))}
        for reg in regmap:
            name = reg.port_name
            if reg.access == "rw":
                if reg.fields:
                    members[name] = Out(data.FlexibleLayout(reg.width, {
                        f.name.lower(): data.Field(unsigned(f.width), f.bit)
                        for f in _stored(reg)}))
                    for f in reg.fields:
                        if reg.field_access(f) == "pulse":
                            members[f.name.lower()] = Out(1)
                else:
                    members[name] = Out(_port_shape(reg))
                if reg.commit:
                    members[f"{name}_commit"] = Out(1)
            elif reg.access == "w1c":
                sticky = reg.mask_of("w1c")
                members[name] = In(unsigned(sticky.bit_length()))
                for f in reg.fields:
                    if reg.field_access(f) == "ro":
                        members[f.name.lower()] = In(unsigned(f.width))
            elif reg.source == "port":
                members[name] = In(_port_shape(reg))
            elif reg.source == "slave" and reg.name != BUS_ERROR_COUNTER:
                raise ValueError(f"{reg.name}: the slave keeps no register of that name")
        super().__init__(members)
        # BUS_ERRORS, kept here (not a port; a testbench may preset it to see it saturate)
        self.bus_error_count = Signal(DATA_BITS, name="bus_errors")
        # the channel holding registers: a request taken and not yet performed (not ports;
        # the formal proof ties its outstanding-request counts to them)
        self.aw_held, self.w_held, self.ar_held = Signal(), Signal(), Signal()

    def elaborate(self, platform):
        m = Module()
        ch = self._channels(m)
        errors = Signal(2)         # SLVERR / DECERR answered this cycle (read, write)
        config_sat = Signal()      # a write to a register with limits was saturated
        reads, writes, pulses, clear_counters = self._register_file(m, ch, errors, config_sat)
        # pulses: high in the one cycle after the write that fires them
        m.d.sync += [p.eq(0) for p in pulses]
        self._decode(m, ch, reads, writes)
        self._count_bus_errors(m, ch, errors, clear_counters)
        return m

    def _channels(self, m) -> _Channels:
        """The channel holding registers and the responses: AW, W and AR are each taken
        into a holding register while nothing waits on their side; a write is performed once
        both AW and W are held, a read the cycle after AR is taken."""
        bus = self.axil
        aw_held, w_held, ar_held = self.aw_held, self.w_held, self.ar_held
        aw_addr, ar_addr = Signal(ADDR_BITS), Signal(ADDR_BITS)
        w_data, w_strb = Signal(DATA_BITS), Signal(DATA_BITS // 8)
        m.d.comb += [bus.awready.eq(~aw_held & ~bus.bvalid),
                     bus.wready.eq(~w_held & ~bus.bvalid),
                     bus.arready.eq(~ar_held & ~bus.rvalid)]
        with m.If(bus.awvalid & bus.awready):
            m.d.sync += [aw_held.eq(1), aw_addr.eq(bus.awaddr)]
        with m.If(bus.wvalid & bus.wready):
            m.d.sync += [w_held.eq(1), w_data.eq(bus.wdata), w_strb.eq(bus.wstrb)]
        with m.If(bus.arvalid & bus.arready):
            m.d.sync += [ar_held.eq(1), ar_addr.eq(bus.araddr)]
        with m.If(bus.bvalid & bus.bready):
            m.d.sync += bus.bvalid.eq(0)
        with m.If(bus.rvalid & bus.rready):
            m.d.sync += bus.rvalid.eq(0)

        do_write = Signal()
        m.d.comb += do_write.eq(aw_held & w_held)     # bvalid is low whenever both are held
        wresp, rresp = Signal(2), Signal(2)
        rvalue = Signal(DATA_BITS)
        lanes = Signal(DATA_BITS)                      # WSTRB as a bit mask
        m.d.comb += lanes.eq(Cat(*(w_strb[i].replicate(8) for i in range(DATA_BITS // 8))))
        wbits = Signal(DATA_BITS)                      # bits written to 1 in enabled lanes
        m.d.comb += wbits.eq(w_data & lanes)
        with m.If(do_write):
            m.d.sync += [aw_held.eq(0), w_held.eq(0), bus.bvalid.eq(1), bus.bresp.eq(wresp)]
        with m.If(ar_held):
            m.d.sync += [ar_held.eq(0), bus.rvalid.eq(1), bus.rresp.eq(rresp),
                         bus.rdata.eq(rvalue)]
        return _Channels(aw_addr, ar_addr, lanes, wbits, do_write, wresp, rresp, rvalue)

    def _register_file(self, m, ch, errors, config_sat):
        """Every register of the map: word index -> read: (value, [sync statements on the
        read: latches]); write: None (read only: SLVERR) or [(domain, statement)]. ->
        (reads, writes, the pulse outputs, the CLEAR_COUNTERS pulse or None)."""
        reads, writes, pulses = {}, {}, []
        clear_counters = None
        for reg in self.regmap:
            first = reg.offset // WORD_BYTES
            if reg.access == "rw" and reg.fields:
                clear = self._rw_fields(m, reg, first, ch, reads, writes, pulses)
                clear_counters = clear if clear is not None else clear_counters
            elif reg.access == "rw":
                self._rw_words(m, reg, first, ch, reads, writes, pulses, config_sat)
            elif reg.access == "w1c":
                self._w1c(m, reg, first, ch, reads, writes, errors, config_sat)
            else:                                   # ro: const, port or slave
                self._read_only(reg, first, reads, writes)
        return reads, writes, pulses, clear_counters

    def _rw_fields(self, m, reg, first, ch, reads, writes, pulses):
        """A bit-field rw register: its stored fields, and its pulse fields (high the cycle
        after a write of 1). Returns the CLEAR_COUNTERS pulse if it has it."""
        name, clear_counters = reg.port_name, None
        keep = reg.mask_of("rw")
        store = Signal(reg.width, init=reg.resets[0], name=f"{name}_q")
        m.d.comb += getattr(self, name).as_value().eq(store & keep)
        reads[first] = (store & keep, [])
        writes[first] = [("sync", store.eq((store & ~(ch.lanes & keep)) | (ch.wbits & keep)))]
        for f in reg.fields:
            if reg.field_access(f) == "pulse":
                pulse = getattr(self, f.name.lower())
                pulses.append(pulse)
                writes[first].append(("sync", pulse.eq(ch.wbits[f.bit])))
                if f.name == CLEAR_FIELD:
                    clear_counters = pulse
        return clear_counters

    def _rw_words(self, m, reg, first, ch, reads, writes, pulses, config_sat):
        """A rw register of `count` words, saturated to its limits where it has them, with
        its commit pulse after the last word."""
        name = reg.port_name
        stores = [Signal(reg.width, init=reg.resets[k], name=f"{name}_{k}_q")
                  for k in range(reg.count)]
        m.d.comb += getattr(self, name).eq(Cat(*stores))
        for k, store in enumerate(stores):
            merged = (store & ~ch.lanes[:reg.width]) | ch.wbits[:reg.width]
            writes[first + k] = _limited_write(reg, store, merged, config_sat)
            reads[first + k] = (store, [])
        if reg.commit:
            commit = getattr(self, f"{name}_commit")
            pulses.append(commit)
            writes[first + reg.count - 1].append(("sync", commit.eq(1)))

    def _w1c(self, m, reg, first, ch, reads, writes, errors, config_sat):
        """STATUS: sticky bits set by the port (and by bus errors and saturated writes),
        cleared by writing 1; its ro fields read beside them."""
        mask = reg.mask_of("w1c")
        sticky = Signal(mask.bit_length(), name=f"{reg.name.lower()}_q")
        clear = Signal.like(sticky, name=f"{reg.name.lower()}_clear")
        bus_bit = Const(1 << reg.field(BUS_ERROR_FIELD).bit, len(sticky))
        sat_bit = Const(1 << reg.field(CONFIG_SAT_FIELD).bit, len(sticky))
        setting = (getattr(self, reg.port_name) | Mux(errors != 0, bus_bit, 0)
                   | Mux(config_sat, sat_bit, 0))
        m.d.sync += sticky.eq(((sticky & ~clear) | setting) & mask)
        value = sticky
        for f in reg.fields:
            if reg.field_access(f) == "ro":
                value = value | (getattr(self, f.name.lower()) << f.bit)
        reads[first] = (value, [])
        writes[first] = [("comb", clear.eq(ch.wbits & mask))]

    def _read_only(self, reg, first, reads, writes):
        """A ro register (a constant, a port or the slave's bus-error count); an element
        wider than a word is read low word first, which latches the rest."""
        name = reg.port_name
        if reg.source == "const":
            source = Const(reg.resets[0], reg.width)
        elif reg.source == "slave":
            source = self.bus_error_count
        else:
            source = Value.cast(getattr(self, name))
        for k in range(reg.count):
            v = source[reg.width * k:reg.width * (k + 1)]
            base = first + k * reg.words_per_element
            if reg.words_per_element == 1:
                reads[base], writes[base] = (v, []), None
                continue
            latch = Signal(reg.width - DATA_BITS, name=f"{name}_{k}_latch")
            reads[base], writes[base] = (v[:DATA_BITS], [latch.eq(v[DATA_BITS:])]), None
            for p in range(1, reg.words_per_element):
                reads[base + p] = (latch[DATA_BITS * (p - 1):DATA_BITS * p], [])
                writes[base + p] = None

    def _decode(self, m, ch, reads, writes):
        """Write decode (the cycle do_write is high) and read decode (the cycle ar_held is
        high); an unmapped word answers DECERR, a write to a read-only one SLVERR."""
        m.d.comb += ch.wresp.eq(RESP_DECERR)
        with m.Switch(ch.aw_addr[2:]):
            for i, stmts in sorted(writes.items()):
                with m.Case(i):
                    m.d.comb += ch.wresp.eq(RESP_SLVERR if stmts is None else RESP_OKAY)
                    with m.If(ch.do_write):
                        for domain, stmt in stmts or ():
                            m.d[domain] += stmt
        m.d.comb += [ch.rresp.eq(RESP_DECERR), ch.rvalue.eq(0)]
        with m.Switch(ch.ar_addr[2:]):
            for i, (value, latches) in sorted(reads.items()):
                with m.Case(i):
                    m.d.comb += [ch.rresp.eq(RESP_OKAY), ch.rvalue.eq(value)]
                    with m.If(self.ar_held):
                        m.d.sync += latches

    def _count_bus_errors(self, m, ch, errors, clear_counters):
        """STATUS.BUS_ERROR (in _w1c) and the saturating counter, cleared by the
        CLEAR_COUNTERS pulse like the datapath's counters."""
        bus_errors = self.bus_error_count
        m.d.comb += errors.eq(Cat(self.ar_held & (ch.rresp != RESP_OKAY),
                                  ch.do_write & (ch.wresp != RESP_OKAY)))
        base = Mux(clear_counters, 0, bus_errors) if clear_counters is not None else bus_errors
        total = Signal(DATA_BITS + 1)
        m.d.comb += total.eq(base + errors[0] + errors[1])
        m.d.sync += bus_errors.eq(Mux(total[DATA_BITS], (1 << DATA_BITS) - 1, total))
