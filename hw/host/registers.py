"""The accelerator's register map: one definition per robot (docs/REGISTERS.md and the C header
are generated from it; the AXI4-Lite slave hw/host/axi_lite.py serves it).

    regmap = register_map(robot)          # RegisterMap: a tuple of Register records
    text = markdown(regmap)               # the register section of docs/REGISTERS.md
    text = c_header(regmap)               # #defines for the Zynq PS (offsets, fields, resets)

32-bit words at byte offsets in a 12-bit (4 KiB) space; every word not listed is unmapped.
Reset values and widths come from the models (golden.fixed.*, hw.taskspace.gate), never typed
by hand; n (the FACTORS array) comes from the robot.

Access kinds (Register.access; a register with fields gives each field its own, Field.access):
    ro     read only: a write answers SLVERR and changes nothing
    rw     read / write (the bits above `width` read 0 and ignore writes)
    w1c    sticky bits set by the hardware; writing 1 clears a bit, 0 leaves it
    pulse  (fields only) writing 1 gives a one-cycle pulse; reads 0
A read-only register's value is a constant of the map (source "const": ID, VERSION), a port
of the slave driven by the datapath ("port") or kept by the slave itself ("slave":
BUS_ERRORS). A register wider than 32 bits spans consecutive words, low word first: reading
the low word latches the others, which the following reads return, so a 64-bit read (low,
then high) is atomic (the amaranth-soc CSR convention). An array (count > 1) has one element a
word (stride 4). A `commit` array (SEGMENT) is a set of shadow registers: a write to its last
word commits the whole array (a one-cycle pulse with every word).
"""
from __future__ import annotations

import inspect
import re
from dataclasses import dataclass

ADDR_BITS = 12                     # byte address bits of the AXI4-Lite port: a 4 KiB space
DATA_BITS = 32                     # bus word
WORD_BYTES = DATA_BITS // 8
ID_VALUE = 0x434F524B              # "CORK"
VERSION = (1, 3)                   # (major, minor): VERSION reads major << 16 | minor
# WATCHDOG's reset value, in cycles. Reason: at least WATCHDOG_MARGIN times the worst-case
# step latency the design measures for itself (sim.step.cycles_by_update, every gate
# pattern; tests/test_soak.py checks the margin against that measurement), so a host pausing
# inside a frame or a full pipeline never trips it, and at most a tenth of a 1 kHz control
# period at the 100 MHz fabric clock (100,000 cycles), so a hung step is caught long before
# the robot misses its torque. A power of two: one comparator bit.
WATCHDOG_RESET = 1 << 13
WATCHDOG_MARGIN = 16
FACTORS_BASE = 0x100               # the gate's impact factors, 3 x n words ...
SEGMENT_BASE = 0x200               # ... must end below the segment's shadow registers
ACCESS = ("ro", "rw", "w1c")
FIELD_ACCESS = ("ro", "rw", "w1c", "pulse")
SOURCES = ("const", "port", "slave")


@dataclass(frozen=True)
class Field:
    """A named bit field of a register: bits bit .. bit + width - 1. access: "" (the
    register's), or one of FIELD_ACCESS; reset: the field's value after reset."""
    name: str
    bit: int
    width: int
    doc: str
    access: str = ""
    reset: int = 0

    @property
    def mask(self) -> int:
        return ((1 << self.width) - 1) << self.bit


@dataclass(frozen=True)
class Register:
    """One register or register array.

    offset: byte offset of its first word; width: its bits (a register wider than DATA_BITS
    spans consecutive words, low word first); count: elements (an array has one element a
    word); reset: the value after reset (an int, or one per element for an array whose
    elements differ), the bits as read over the bus; fields: for a bit-field register, its
    named fields (their resets make up `reset`); elements: names of an array's elements (the
    C header's and docs' names for them); signed: the value is two's complement (how the
    datapath reads it; the bus sees the bits); source: where a read-only value comes from
    (SOURCES); port: the slave's port for the register ("" = the name in lower case);
    commit: writing the last element commits the whole array; limits: (lo, hi), the values a
    written word may hold (signed when the register is): the slave saturates a word outside
    them to the nearer bound and sets STATUS.CONFIG_SAT (`clamp`)."""
    name: str
    offset: int
    access: str
    width: int
    reset: int | tuple = 0
    count: int = 1
    doc: str = ""
    fields: tuple = ()
    elements: tuple = ()
    signed: bool = False
    source: str = "port"
    port: str = ""
    commit: bool = False
    limits: tuple | None = None

    def __post_init__(self):
        if self.access not in ACCESS:
            raise ValueError(f"{self.name}: access {self.access!r} not in {ACCESS}")
        if self.source not in SOURCES:
            raise ValueError(f"{self.name}: source {self.source!r} not in {SOURCES}")
        if self.width < 1 or (self.count > 1 and self.width > DATA_BITS):
            raise ValueError(f"{self.name}: width {self.width} (an array element is one word)")
        if self.width > DATA_BITS and self.access != "ro":
            raise ValueError(f"{self.name}: only a read-only register may span words")
        if self.offset % WORD_BYTES:
            raise ValueError(f"{self.name}: offset 0x{self.offset:03X} is not word aligned")
        if self.elements and len(self.elements) != self.count:
            raise ValueError(f"{self.name}: {len(self.elements)} element names, {self.count} "
                             "elements")
        resets = self.resets
        if len(resets) != self.count:
            raise ValueError(f"{self.name}: {len(resets)} reset values, {self.count} elements")
        for r in resets:
            if not 0 <= r < (1 << self.width):
                raise ValueError(f"{self.name}: reset {r:#x} does not fit {self.width} bits")
        if self.limits is not None:
            lo, hi = self.limits
            if self.access != "rw" or self.fields or not (self.value_range[0] <= lo <= hi
                                                          <= self.value_range[1]):
                raise ValueError(f"{self.name}: limits {self.limits} (a plain rw register, "
                                 f"within its {self.width} bits)")
            if any(self.clamp(r)[1] for r in resets):
                raise ValueError(f"{self.name}: a reset value is outside its limits")
        used = 0
        for f in self.fields:
            if f.access and f.access not in FIELD_ACCESS:
                raise ValueError(f"{self.name}.{f.name}: access {f.access!r}")
            if f.bit < 0 or f.width < 1 or f.bit + f.width > self.width:
                raise ValueError(f"{self.name}.{f.name}: bits {f.bit}..{f.bit + f.width - 1} "
                                 f"outside the register's {self.width}")
            if used & f.mask:
                raise ValueError(f"{self.name}.{f.name} overlaps another field")
            if not 0 <= f.reset < (1 << f.width):
                raise ValueError(f"{self.name}.{f.name}: reset {f.reset} does not fit")
            used |= f.mask
        if self.fields and resets != (sum(f.reset << f.bit for f in self.fields),):
            raise ValueError(f"{self.name}: reset differs from its fields' resets")

    @property
    def resets(self) -> tuple:
        """One reset value per element."""
        if isinstance(self.reset, tuple):
            return tuple(int(r) for r in self.reset)
        return (int(self.reset),) * self.count

    @property
    def words_per_element(self) -> int:
        return -(-self.width // DATA_BITS)

    @property
    def value_range(self) -> tuple:
        """(smallest, largest) value the register's bits can hold."""
        if self.signed:
            return -(1 << (self.width - 1)), (1 << (self.width - 1)) - 1
        return 0, (1 << self.width) - 1

    def value_of(self, bits) -> int:
        """The value a word's low `width` bits hold (two's complement when signed)."""
        bits &= (1 << self.width) - 1
        return bits - (1 << self.width) if self.signed and bits >> (self.width - 1) else bits

    def clamp(self, bits) -> tuple:
        """(the bits the register holds after `bits` is written, saturated?): the value
        limited to `limits` (the identity without limits)."""
        bits &= (1 << self.width) - 1
        if self.limits is None:
            return bits, False
        v = self.value_of(bits)
        c = min(max(v, self.limits[0]), self.limits[1])
        return c & ((1 << self.width) - 1), c != v

    @property
    def size(self) -> int:
        """Bytes the register occupies."""
        return self.count * self.words_per_element * WORD_BYTES

    @property
    def end(self) -> int:
        """First byte offset after the register."""
        return self.offset + self.size

    @property
    def port_name(self) -> str:
        return self.port or self.name.lower()

    def field(self, name) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"{self.name} has no field {name}")

    def field_access(self, f: Field) -> str:
        return f.access or self.access

    def mask_of(self, *accesses) -> int:
        """Bits of one element whose access is one of `accesses` (a register without fields:
        all its bits, if its access is)."""
        if not self.fields:
            return (1 << self.width) - 1 if self.access in accesses else 0
        return sum(f.mask for f in self.fields if self.field_access(f) in accesses)

    def element_name(self, k) -> str:
        return str(self.elements[k]) if self.elements else str(k)


def _part_name(part, parts) -> str:
    """LO, HI (two words) or LO, HI1, HI2, ..."""
    return "LO" if part == 0 else "HI" if parts == 2 else f"HI{part}"


@dataclass(frozen=True)
class Word:
    """One mapped 32-bit word: register `reg`, element `index`, `part` (0: the low word of a
    wide register), its byte offset and reset bits."""
    reg: Register
    index: int
    part: int
    offset: int

    @property
    def name(self) -> str:
        base = self.reg.name
        if self.reg.count > 1:
            base += f"[{self.reg.element_name(self.index)}]"
        if self.reg.words_per_element > 1:
            base += "_" + _part_name(self.part, self.reg.words_per_element)
        return base

    @property
    def bits(self) -> int:
        """Bits of the register in this word."""
        return min(DATA_BITS, self.reg.width - DATA_BITS * self.part)

    @property
    def reset(self) -> int:
        return (self.reg.resets[self.index] >> (DATA_BITS * self.part)) & ((1 << DATA_BITS) - 1)


@dataclass(frozen=True)
class RegisterMap:
    """The register map of one robot: `registers` in offset order; checked for overlaps and
    for the 12-bit space."""
    robot: str
    n: int
    registers: tuple

    def __post_init__(self):
        end = 0
        prev = None
        for r in self.registers:
            if r.offset < end:
                raise ValueError(f"{r.name} at 0x{r.offset:03X} overlaps {prev.name} "
                                 f"(ends at 0x{end:03X})")
            if r.end > (1 << ADDR_BITS):
                raise ValueError(f"{r.name} ends at 0x{r.end:X}, beyond the {ADDR_BITS}-bit space")
            end, prev = r.end, r
        names = [r.name for r in self.registers]
        if len(set(names)) != len(names):
            raise ValueError("register names are not unique")

    def __getitem__(self, name) -> Register:
        for r in self.registers:
            if r.name == name:
                return r
        raise KeyError(name)

    def __iter__(self):
        return iter(self.registers)

    def words(self) -> list:
        """Every mapped word, in offset order."""
        out = []
        for r in self.registers:
            off = r.offset
            for k in range(r.count):
                for p in range(r.words_per_element):
                    out.append(Word(r, k, p, off))
                    off += WORD_BYTES
        return out

    def word_at(self, offset) -> Word | None:
        """The word at a byte offset (its low two bits ignored), or None (unmapped)."""
        offset &= ~(WORD_BYTES - 1)
        for w in self.words():
            if w.offset == offset:
                return w
        return None


# ---- the definition --------------------------------------------------------------------------

def _flag_fields():
    """STATUS bits 0 .. FLAG_BITS-1: one w1c field per golden.fixed.datapath.formats.FLAG_*
    (doc: the comment beside its definition there)."""
    from golden.fixed.datapath import formats
    source = inspect.getsource(formats)
    fields = []
    for name in dir(formats):
        if not name.startswith("FLAG_") or name == "FLAG_BITS":
            continue
        value = getattr(formats, name)
        bit = value.bit_length() - 1
        if value != 1 << bit or bit >= formats.FLAG_BITS:
            raise ValueError(f"formats.{name} = {value:#x} is not one bit below FLAG_BITS")
        found = re.search(rf"^{name}\s*=.*#\s*(.+)$", source, re.M)
        doc = found.group(1).strip() if found else f"result flag {name}"
        fields.append(Field(name[len("FLAG_"):], bit, 1, f"sticky: a result had {name}: {doc}"))
    return tuple(sorted(fields, key=lambda f: f.bit))


def _bits_for(count) -> int:
    return max(1, (count - 1).bit_length())


def _control_fields() -> tuple:
    """CONTROL's fields: run, the two pulses (SOFT_RESET, CLEAR_COUNTERS) and the step's
    options."""
    from golden.fixed.taskspace import control_step as cs
    law_names = ", ".join(f"{k} {name!r}" for k, name in enumerate(cs.LAWS))
    return (
        Field("RUN", 0, 1, "1: state frames are accepted; 0 stalls the input stream",
              "rw", 1),
        Field("SOFT_RESET", 1, 1, "write 1: a one-cycle pulse that resets the datapath and the "
              "frame input (not the registers, the counters or a result frame already begun); "
              "the trajectory unit forgets its segment: write the last SEGMENT word again; "
              "the frames it discards count in LOST_STEPS; reads 0", "pulse"),
        Field("GATE", 2, 1, "the approximation gate's enable (0: every group recomputed)", "rw"),
        Field("TRAJECTORY", 3, 1, "1: state frames carry a tick and their targets come from "
              "the trajectory unit (a segment must be loaded, or the stream stalls); 0: frames "
              "carry the targets. Sampled at each frame's header", "rw"),
        Field("GRAVITY_FREE", 4, 1, "1: output tau - g(q)", "rw"),
        Field("LAW", 5, _bits_for(len(cs.LAWS)),
              f"control law, an index into golden.fixed.taskspace.control_step.LAWS ({law_names})",
              "rw"),
        Field("CLEAR_COUNTERS", 6, 1, "write 1: a one-cycle pulse that clears STEPS, "
              "CYCLES_LAST, CYCLES_MAX, DROPPED_FRAMES, CHECKSUM_ERRORS, BUS_ERRORS, "
              "WATCHDOG_TRIPS and LOST_STEPS (not UPDATES / SKIPS: SOFT_RESET clears those); "
              "reads 0", "pulse"),
    )


def _status_fields() -> tuple:
    """STATUS's fields: the sticky result flags, the frame / bus / watchdog / saturation
    errors (w1c) and BUSY."""
    from golden.fixed.datapath.formats import FLAG_BITS
    return (
        *_flag_fields(),
        Field("FRAME_ERROR", FLAG_BITS, 1,
              "sticky: a state frame was dropped (malformed or its checksum wrong)", "w1c"),
        Field("BUS_ERROR", FLAG_BITS + 1, 1, "sticky: a bus access was answered SLVERR or DECERR",
              "w1c"),
        Field("WATCHDOG", FLAG_BITS + 2, 1, "sticky: the watchdog tripped (WATCHDOG_TRIPS "
              "counts it; LOST_STEPS the steps it discarded)", "w1c"),
        Field("CONFIG_SAT", FLAG_BITS + 3, 1, "sticky: a written KP, KV, KN or DAMPING word "
              "was outside its limits and was saturated to the nearer one (read it back)",
              "w1c"),
        Field("BUSY", 16, 1, "the accelerator holds work (read only, not sticky)", "ro"),
    )


def register_map(robot) -> RegisterMap:
    """The register map of `robot` (a golden.robot.Robot: its name, n and impact factors).
    Raises ValueError when its FACTORS array (3 x n words) would not fit below SEGMENT_BASE."""
    from golden.fixed.datapath.formats import TORQUE, WORD
    from golden.fixed.taskspace import control_step as cs
    from golden.fixed.taskspace import gate
    from golden.fixed.taskspace.trajectory import SEGMENT_WORDS
    from hw.taskspace.gate import COUNTER_BITS

    n = int(robot.n)
    groups = len(gate.GROUP_NAMES)
    if n < 1 or FACTORS_BASE + WORD_BYTES * groups * n > SEGMENT_BASE:
        raise ValueError(
            f"robot {robot.name!r}: {n} joints need {groups} x {n} FACTORS words at "
            f"0x{FACTORS_BASE:03X}, which would not fit below the segment block at "
            f"0x{SEGMENT_BASE:03X} (at most {(SEGMENT_BASE - FACTORS_BASE) // WORD_BYTES // groups}"
            " joints)")
    factors, fracs = gate.factor_words(robot)
    kp, kv = (tuple(int(x) for x in k[0]) for k in cs.gains_fixed(400.0, 40.0, 1))
    damping = int(cs.damping_fixed(cs.DEFAULT_DAMPING, 1)[0])
    axes = cs.TASK_AXES
    group_names = ", ".join(gate.GROUP_NAMES)

    control, status = _control_fields(), _status_fields()
    regs = [
        Register("ID", 0x000, "ro", WORD, ID_VALUE, doc='identification: "CORK" in ASCII',
                 source="const"),
        Register("VERSION", 0x004, "ro", WORD, VERSION[0] << 16 | VERSION[1],
                 doc=f"register map version: major << 16 | minor ({VERSION[0]}.{VERSION[1]})",
                 source="const"),
        Register("CONTROL", 0x008, "rw", max(f.bit + f.width for f in control),
                 sum(f.reset << f.bit for f in control), doc="run, reset and the step's options",
                 fields=control),
        Register("STATUS", 0x00C, "w1c", max(f.bit + f.width for f in status), 0,
                 doc="sticky flags (OR of every result's flags), errors; BUSY",
                 fields=status, port="flags_set"),
        Register("THRESHOLD", 0x010, "rw", gate.THRESHOLD.width, 0,
                 doc=f"the gate's threshold (golden.fixed.taskspace.gate.THRESHOLD, "
                     f"2^-{gate.THRESHOLD.frac}: a relative change)"),
        Register("DAMPING", 0x014, "rw", cs.DAMPING.width, damping, signed=True,
                 limits=cs.DAMPING_WORDS,
                 doc=f"damping of Lambda (ts_damping, 2^-{cs.DAMPING.frac}; reset "
                     f"{cs.DEFAULT_DAMPING}; saturated to [0, 1); a step takes it when it is "
                     "accepted)"),
        Register("RATE_LIMIT", 0x018, "rw", TORQUE.width, 0, signed=True,
                 doc=f"torque-rate limit per step (TORQUE, 2^-{TORQUE.frac} N m; 0 or negative: "
                     "off)"),
        Register("KN", 0x01C, "rw", cs.GAIN.width, 0, signed=True, limits=cs.GAIN_WORDS,
                 doc=f"null-space damping gain (ts_gain, 2^-{cs.GAIN.frac}; saturated at 0; a "
                     "step takes it when it is accepted)"),
        Register("KP", 0x020, "rw", cs.GAIN.width, kp, axes, signed=True, limits=cs.GAIN_WORDS,
                 doc=f"position gains per task axis (ts_gain, 2^-{cs.GAIN.frac}; reset 400; "
                     "saturated at 0; a step takes them when it is accepted)"),
        Register("KV", 0x040, "rw", cs.GAIN.width, kv, axes, signed=True, limits=cs.GAIN_WORDS,
                 doc=f"velocity gains per task axis (ts_gain, 2^-{cs.GAIN.frac}; reset 40; "
                     "saturated at 0; a step takes them when it is accepted)"),
        Register("WATCHDOG", 0x060, "rw", WORD, WATCHDOG_RESET,
                 doc="watchdog bound in cycles (0: off): work held without progress (no state "
                     "word taken, no step started, no result frame begun) for this many cycles, "
                     "output back-pressure not counted, trips it: the datapath and the frame "
                     f"input reset as by SOFT_RESET, WATCHDOG_TRIPS and LOST_STEPS count it, "
                     f"STATUS.WATCHDOG is set (reset {WATCHDOG_RESET}: >= {WATCHDOG_MARGIN} x "
                     "the worst-case step, sim.step.cycles_by_update)"),
        Register("STEPS", 0x080, "ro", 2 * WORD, 0,
                 doc="control steps completed (64 bits: read the low word first)"),
        Register("CYCLES_LAST", 0x088, "ro", COUNTER_BITS, 0,
                 doc="cycles of the last step (state accepted -> torque valid)"),
        Register("CYCLES_MAX", 0x08C, "ro", COUNTER_BITS, 0,
                 doc="the most cycles a step took since the counters were cleared"),
        Register("UPDATES", 0x090, "ro", COUNTER_BITS, 0, groups, elements=gate.GROUP_NAMES,
                 doc=f"steps that recomputed each matrix group ({group_names})"),
        Register("SKIPS", 0x0A0, "ro", COUNTER_BITS, 0, groups, elements=gate.GROUP_NAMES,
                 doc=f"steps that reused each matrix group ({group_names})"),
        Register("DROPPED_FRAMES", 0x0B0, "ro", COUNTER_BITS, 0,
                 doc="state frames dropped (malformed or a wrong checksum)"),
        Register("BUS_ERRORS", 0x0B4, "ro", COUNTER_BITS, 0, source="slave",
                 doc="bus accesses answered SLVERR or DECERR (saturates)"),
        Register("WATCHDOG_TRIPS", 0x0B8, "ro", COUNTER_BITS, 0,
                 doc="watchdog trips (saturates)"),
        Register("LOST_STEPS", 0x0BC, "ro", COUNTER_BITS, 0,
                 doc="state frames discarded by a watchdog trip or SOFT_RESET without a result "
                     "frame: steps started whose result frame was not begun, plus a frame "
                     "being read or waiting in the frame input (saturates)"),
        Register("CHECKSUM_ERRORS", 0x0C0, "ro", COUNTER_BITS, 0,
                 doc="state frames dropped for a wrong checksum word (a word changed on the "
                     "way; each also counts in DROPPED_FRAMES, which adds the malformed ones; "
                     "saturates)"),
        Register("FACTORS", FACTORS_BASE, "rw", gate.FACTOR_BITS,
                 tuple(w for row in factors for w in row), groups * n,
                 elements=tuple(f"{g}_{i}" for g in gate.GROUP_NAMES for i in range(n)),
                 doc=f"the gate's impact factors F[g][i] at 0x{FACTORS_BASE:03X} + 4 (g n + i), "
                     f"unsigned, 2^-frac[g] (frac {', '.join(map(str, fracs))} for "
                     f"{group_names})"),
        Register("SEGMENT", SEGMENT_BASE, "rw", WORD, 0, len(SEGMENT_WORDS),
                 elements=tuple(SEGMENT_WORDS), signed=True, commit=True,
                 doc="trajectory segment shadow registers (golden.fixed.taskspace.trajectory."
                     "SEGMENT_WORDS); writing the last word commits the segment"),
    ]
    return RegisterMap(robot.name, n, tuple(regs))


# ---- exports ---------------------------------------------------------------------------------

def _hex(x, bits=32) -> str:
    return f"0x{x:0{max(1, -(-bits // 4))}X}"


def _bits_text(bit, width) -> str:
    return str(bit) if width == 1 else f"{bit + width - 1}:{bit}"


def _cell(text) -> str:
    """Text for a Markdown table cell (a bare | would end the cell)."""
    return str(text).replace("|", "\\|")


def markdown(regmap: RegisterMap) -> str:
    """The register section of docs/REGISTERS.md: the table (offset, name, access, width,
    reset, description), the fields of each bit-field register, the arrays' element offsets
    and resets, and the bus rules."""
    from hw.host.axi_lite import READ_LATENCY, WRITE_LATENCY
    L = [f"## Registers ({regmap.robot}, n = {regmap.n})", "",
         f"AXI4-Lite, {DATA_BITS}-bit words, byte offsets in a {ADDR_BITS}-bit "
         f"({(1 << ADDR_BITS) // 1024} KiB) space. Generated by hw.host.registers "
         "(`register_map(robot)`), the one definition; every offset not listed is unmapped.",
         "", "| Offset | Name | Access | Width | Reset | Description |",
         "| --- | --- | --- | --- | --- | --- |"]
    for r in regmap:
        name = r.name + (f"[{r.count}]" if r.count > 1 else "")
        if r.count > 1 or r.words_per_element > 1:
            off = f"0x{r.offset:03X}-0x{r.end - WORD_BYTES:03X}"
        else:
            off = f"0x{r.offset:03X}"
        if r.count > 1 and len(set(r.resets)) > 1:
            reset = "per element (below)"
        else:
            reset = _hex(r.resets[0], r.width) + (" each" if r.count > 1 else "")
        access = r.access + (f" ({r.source})" if r.access == "ro" and r.source != "port" else "")
        doc = r.doc
        if r.limits is not None:
            doc += (f". Limits [{r.limits[0]}, {r.limits[1]}]: a word outside is saturated to "
                    "the nearer one and sets STATUS.CONFIG_SAT")
        L.append(f"| {off} | {name} | {access} | {r.width} | {reset} | {_cell(doc)} |")
    for r in regmap:
        if not r.fields:
            continue
        L += ["", f"### {r.name} fields (0x{r.offset:03X})", "",
              "| Bits | Field | Access | Reset | Description |", "| --- | --- | --- | --- | --- |"]
        for f in r.fields:
            L.append(f"| {_bits_text(f.bit, f.width)} | {f.name} | {r.field_access(f)} | "
                     f"{f.reset} | {_cell(f.doc)} |")
        spare = ((1 << DATA_BITS) - 1) & ~sum(f.mask for f in r.fields)
        L.append(f"\nOther bits (mask {_hex(spare)}) read 0 and ignore writes.")
    for r in regmap:
        if r.count <= 1 or not r.elements:
            continue
        L += ["", f"### {r.name} elements", "", "| Offset | Element | Reset |",
              "| --- | --- | --- |"]
        for k in range(r.count):
            L.append(f"| 0x{r.offset + WORD_BYTES * k:03X} | {r.element_name(k)} | "
                     f"{_hex(r.resets[k], r.width)} |")
    L += ["", "### Access rules", "",
          "- ro: a write answers SLVERR and changes nothing. rw: bits above the width read 0 "
          "and ignore writes. w1c: writing 1 clears a sticky bit, 0 leaves it; a bit the "
          "hardware sets in the same cycle stays set. pulse: writing 1 gives a one-cycle "
          "pulse, the bit reads 0.",
          "- WSTRB is honoured per byte lane; the address's low two bits are ignored.",
          "- An unmapped offset answers DECERR (a read returns 0); a write to a read-only "
          "register answers SLVERR. Both count in BUS_ERRORS and set STATUS.BUS_ERROR.",
          "- A 64-bit register: reading its low word latches the high word, which a later read "
          "of the high word returns (read low, then high: an atomic 64-bit value).",
          "- SEGMENT: shadow registers; a write to the last word commits the whole segment.",
          f"- Latency (hw/host/axi_lite.py): a read's data {READ_LATENCY} cycles after its AR "
          f"handshake, a write's response {WRITE_LATENCY} cycles after the later of its AW and "
          "W handshakes; a response is held until taken."]
    return "\n".join(L) + "\n"


def _c_name(s) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", str(s)).upper()


def c_header(regmap: RegisterMap, prefix="CORKI") -> str:
    """A C header for the Zynq PS: byte offsets, widths, resets, field shifts / masks, array
    counts / strides and element offsets, as #defines (unsigned constants)."""
    guard = f"{prefix}_REGS_{_c_name(regmap.robot)}_H"
    P = prefix
    L = ["/* Generated by hw.host.registers.c_header (the register map's one definition): "
         "do not edit. */",
         f"/* Robot {regmap.robot}, n = {regmap.n} joints. */",
         f"#ifndef {guard}", f"#define {guard}", "",
         f"#define {P}_ROBOT_N_JOINTS {regmap.n}u",
         f"#define {P}_REG_SPACE_BYTES 0x{1 << ADDR_BITS:X}u",
         f"#define {P}_AXI_RESP_OKAY 0u", f"#define {P}_AXI_RESP_SLVERR 2u",
         f"#define {P}_AXI_RESP_DECERR 3u", ""]
    for r in regmap:
        N = f"{P}_{_c_name(r.name)}"
        L.append(f"/* 0x{r.offset:03X} {r.name}{f'[{r.count}]' if r.count > 1 else ''} "
                 f"{r.access}: {r.doc.replace('*/', '* /')} */")
        L.append(f"#define {N}_OFFSET 0x{r.offset:03X}u")
        L.append(f"#define {N}_WIDTH {r.width}u")
        if r.limits is not None:           # as the register's bits (two's complement)
            mask = (1 << r.width) - 1
            L.append(f"#define {N}_LIMIT_LO {_hex(r.limits[0] & mask)}u")
            L.append(f"#define {N}_LIMIT_HI {_hex(r.limits[1] & mask)}u")
        if r.words_per_element > 1:
            for p in range(r.words_per_element):
                part = _part_name(p, r.words_per_element)
                L.append(f"#define {N}_{part}_OFFSET 0x{r.offset + WORD_BYTES * p:03X}u")
        if r.count > 1:
            L.append(f"#define {N}_COUNT {r.count}u")
            L.append(f"#define {N}_STRIDE {WORD_BYTES * r.words_per_element}u")
            L.append(f"#define {N}_OFFSET_OF(i) ({N}_OFFSET + {N}_STRIDE * (unsigned)(i))")
        if r.count == 1 or len(set(r.resets)) == 1:
            if r.width <= DATA_BITS:
                L.append(f"#define {N}_RESET {_hex(r.resets[0])}u")
            else:
                L.append(f"#define {N}_RESET {_hex(r.resets[0], r.width)}ull")
        if r.elements:
            for k in range(r.count):
                E = f"{N}_{_c_name(r.element_name(k))}"
                L.append(f"#define {E}_OFFSET 0x{r.offset + WORD_BYTES * k:03X}u")
                if len(set(r.resets)) > 1:
                    L.append(f"#define {E}_RESET {_hex(r.resets[k])}u")
        elif len(set(r.resets)) > 1:
            for k in range(r.count):
                L.append(f"#define {N}_RESET_{k} {_hex(r.resets[k])}u")
        for f in r.fields:
            F = f"{N}_{_c_name(f.name)}"
            L.append(f"#define {F}_SHIFT {f.bit}u")
            L.append(f"#define {F}_MASK {_hex(f.mask)}u")
            L.append(f"#define {F}_RESET {f.reset}u")
        if r.fields:
            for acc in FIELD_ACCESS:
                mask = r.mask_of(acc)
                if mask:
                    L.append(f"#define {N}_{acc.upper()}_MASK {_hex(mask)}u")
        L.append("")
    L += [f"#endif /* {guard} */", ""]
    return "\n".join(L)
