"""AXI4-Stream frames between the host and the accelerator: state frames in, result frames out.

The frame format (docs/REGISTERS.md is generated from `markdown`): 32-bit words, TLAST on the
last word of a frame, and that last word is the frame's checksum: CRC-32 (CHECKSUM, the
Ethernet / zlib CRC) of every word before it, each word least-significant byte first, so a
host computes it with zlib.crc32 of the words as little-endian bytes (`checksum`).

    state frame  header (STATE_MAGIC << 16 | seq), q[n] (ANGLE words), dq[n] (JOINT_VEL), then
                 with CONTROL.TRAJECTORY = 0 the targets p_d[3] (POS), R_d[9] (ROT, row-major),
                 dx_d[6] (LIN_VEL; ANG_VEL), ddx_d[6] (LIN_ACC; ANG_ACC), or with
                 TRAJECTORY = 1 one tick (the trajectory unit evaluates its segment there)
    result frame header (RESULT_MAGIC << 16 | seq of its state frame), tau[n] (TORQUE, after
                 the clamp and the rate limit), flags (golden.fixed.datapath.formats FLAG_*),
                 cycles (state accepted -> tau valid), groups (bit g: matrix group g recomputed,
                 golden.fixed.taskspace.gate.GROUP_NAMES; then expired, early)
    both         then the checksum word (TLAST)

A state frame with a wrong magic, a wrong checksum, or whose TLAST comes before or after its
checksum word, is dropped whole (the words up to its TLAST are consumed) and reported on
`dropped` (one pulse per frame: the top counts them and sets STATUS.FRAME_ERROR); the next
frame is read from its header on. The checksum makes any corruption of up to 32 bits in a row
of a frame (every single or double bit flip, every stuck-at bit that changes a word) a dropped
frame instead of a step on wrong values. The word count is fixed by the mode sampled at the
frame's header, so a host that changes CONTROL.TRAJECTORY between frames gets the new length
from the next header on, and the step uses the frame's mode (FrameIn.mode), whatever the
register says by the time it runs.
"""
from __future__ import annotations

import zlib

from amaranth.hdl import Array, Module, Mux, Signal, unsigned
from amaranth.lib import crc, data, enum, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import FLAG_BITS, WORD
from golden.fixed.taskspace.gate import GROUP_NAMES
from hw.taskspace.trajectory import TARGET_WORDS

STATE_MAGIC = 0x5354        # "ST"
RESULT_MAGIC = 0x5245       # "RE"
SEQ_BITS = 16               # the header's low half: the host's frame number, echoed
MAGIC_SHIFT = 16
WORD_MASK = (1 << WORD) - 1
#: the frames' checksum: CRC-32 with the Ethernet parameters over 32-bit words (reflected
#: input, so a word goes in least-significant byte first: zlib.crc32 of little-endian bytes)
CHECKSUM = crc.catalog.CRC32_ETHERNET(WORD)

#: an AXI4-Stream beat of a 32-bit stream with TLAST (TKEEP / TSTRB all ones, not carried)
BEAT = data.StructLayout({"data": unsigned(WORD), "last": 1})


def state_words(n, trajectory) -> list:
    """(field, index) of each state-frame word after the header, in order."""
    words = [("q", i) for i in range(n)] + [("dq", i) for i in range(n)]
    if trajectory:
        return words + [("tick", 0)]
    return words + [(k, i) for k, w in TARGET_WORDS.items() for i in range(w)]


def result_words(n) -> list:
    """Names of each result-frame word after the header, in order."""
    return [f"tau{i}" for i in range(n)] + ["flags", "cycles", "groups"]


def state_frame_length(n, trajectory) -> int:
    """Words in a state frame: header, state_words, checksum."""
    return 1 + len(state_words(n, trajectory)) + 1


def result_frame_length(n) -> int:
    """Words in a result frame: header, result_words, checksum."""
    return 1 + len(result_words(n)) + 1


def checksum(words) -> int:
    """The checksum word of a frame whose words before it are `words` (CHECKSUM's CRC-32;
    zlib's, which is the same CRC, computes it fast)."""
    return zlib.crc32(b"".join((int(w) & WORD_MASK).to_bytes(4, "little") for w in words))


def sealed(words) -> list:
    """A frame's words (header first, no checksum) with its checksum word appended."""
    words = [int(w) & WORD_MASK for w in words]
    return words + [checksum(words)]


def state_frame(seq, fields, n, trajectory) -> list:
    """A state frame's words, header to checksum. fields: {name: words (ints, any sign: the
    low 32 bits are sent)} holding every state_words(n, trajectory) field."""
    return sealed([(STATE_MAGIC << MAGIC_SHIFT) | (int(seq) & ((1 << SEQ_BITS) - 1))]
                  + [int(list(fields[f])[i]) for f, i in state_words(n, trajectory)])


def result_body(seq, tau, flags, cycles, groups) -> list:
    """A result frame's words without its checksum (what the RTL's frame says before it)."""
    return ([(RESULT_MAGIC << MAGIC_SHIFT) | (int(seq) & ((1 << SEQ_BITS) - 1))]
            + [int(x) & WORD_MASK for x in tau] + [int(flags), int(cycles), int(groups)])


def open_result(words, n) -> list:
    """A received result frame -> its words without the checksum; ValueError (saying which)
    if its length, magic or checksum is wrong."""
    words = [int(w) for w in words]
    if len(words) != result_frame_length(n):
        raise ValueError(f"a result frame of {len(words)} words, not {result_frame_length(n)}")
    if words[0] >> MAGIC_SHIFT != RESULT_MAGIC:
        raise ValueError(f"a result frame with header {words[0]:#010x} (magic not "
                         f"{RESULT_MAGIC:#06x})")
    if checksum(words[:-1]) != words[-1]:
        raise ValueError(f"a result frame whose checksum {words[-1]:#010x} is not its words' "
                         f"{checksum(words[:-1]):#010x}")
    return words[:-1]


def result_layout(n):
    """What FrameOut serialises (ControlStep's result minus the exposed registers)."""
    return data.StructLayout({"tau": data.ArrayLayout(unsigned(WORD), n),
                              "flags": unsigned(FLAG_BITS), "cycles": unsigned(WORD),
                              "updated": unsigned(len(GROUP_NAMES)), "expired": 1, "early": 1})


def groups_word(updated, expired, early):
    """The result frame's `groups` word from its parts (the RTL packs it the same way)."""
    return int(updated) | int(expired) << len(GROUP_NAMES) | int(early) << (len(GROUP_NAMES) + 1)


class _In(enum.Enum, shape=3):
    HEADER = 0
    WORDS = 1
    CHECKSUM = 2                # the payload is in: the next word must be its checksum, TLAST
    DRAIN = 3                   # a malformed frame: consume up to its TLAST
    OFFER = 4                   # a whole frame waits for the step stream


class FrameIn(wiring.Component):
    """State frames (AXI4-Stream beats) -> control steps.

    Ports:
        i           In  stream BEAT (s_axis: data = TDATA, last = TLAST)
        steps       Out stream of `step_layout` (hw.taskspace.control_step.step_layout(n)):
                        a whole frame's words; the fields the mode does not send are 0
        seq         Out the frame's header seq, valid with `steps` (the top queues it for the
                        result frame)
        mode        Out the frame's mode (TRAJECTORY as sampled at its header), valid with
                        `steps`: the step's target source must be this, not the live register
        trajectory  In  CONTROL.TRAJECTORY, sampled at each header
        run         In  CONTROL.RUN: 0 holds i.ready low (the host's stream stalls)
        dropped     Out one-cycle pulse per dropped (malformed) frame
        bad_checksum Out one-cycle pulse when the frame dropped had the right length and a
                        wrong checksum (with `dropped`)
        busy        Out a frame is being read, drained or offered (a header was taken and
                        the frame is neither offered-and-taken nor dropped yet)
    Checksum: a lib.crc Processor (CHECKSUM, the attribute `crc_unit`) takes every word from
    the header on; at the last word its register holds the CRC of the words before, compared
    with the word.
    Timing: one word a cycle while i.ready; a complete frame is offered the cycle after its
    checksum word and i.ready stays low until `steps` takes it (one frame buffered: back-pressure
    reaches the host, nothing is lost or duplicated).
    """

    def __init__(self, n, step_layout):
        self.n = n
        self.lengths = {t: len(state_words(n, t)) for t in (False, True)}
        #: the lib.crc Processor of the frame's words (made here so a proof can name its register)
        self.crc_unit = CHECKSUM.create()
        super().__init__({"i": In(stream.Signature(BEAT)),
                          "steps": Out(stream.Signature(step_layout)),
                          "seq": Out(SEQ_BITS), "mode": Out(1), "trajectory": In(1),
                          "run": In(1),
                          "dropped": Out(1), "bad_checksum": Out(1), "busy": Out(1)})
        # the reader's state, payload word index, frame mode and words (not ports; made here
        # so that a proof's k-induction can tie its reference to them)
        self.state = Signal(_In, name="state")
        self.k = Signal(range(max(self.lengths.values()) + 1), name="k")
        self.traj = Signal(name="traj")
        self.buf = [Signal(WORD, name=f"word{j}") for j in range(max(self.lengths.values()))]

    def elaborate(self, platform):
        m = Module()
        m.submodules.checksum = check = self.crc_unit
        n = self.n
        longest = max(self.lengths.values())
        state = self.state
        k = self.k                                  # payload word index
        traj = self.traj                            # the mode of the frame being read
        seq = Signal(SEQ_BITS)
        buf = self.buf
        beat = self.i.payload
        take = self.i.valid & self.i.ready
        last_k = Signal.like(k)
        m.d.comb += last_k.eq(Mux(traj, self.lengths[True] - 1, self.lengths[False] - 1))

        m.d.comb += self.i.ready.eq(self.run & (state != _In.OFFER))
        m.d.comb += [check.start.eq(take & (state == _In.HEADER)), check.valid.eq(take),
                     check.data.eq(beat.data)]
        with m.If(take):
            with m.Switch(state):
                with m.Case(_In.HEADER):
                    good = (beat.data >> MAGIC_SHIFT) == STATE_MAGIC
                    m.d.sync += [seq.eq(beat.data[:SEQ_BITS]), traj.eq(self.trajectory),
                                 k.eq(0)]
                    with m.If(good & ~beat.last):
                        m.d.sync += state.eq(_In.WORDS)
                    with m.Elif(~beat.last):
                        m.d.sync += state.eq(_In.DRAIN)
                    with m.Else():                  # a header alone, or a bad one-word frame
                        m.d.comb += self.dropped.eq(1)
                with m.Case(_In.WORDS):
                    with m.Switch(k):
                        for j in range(longest):
                            with m.Case(j):
                                m.d.sync += buf[j].eq(beat.data)
                    m.d.sync += k.eq(k + 1)
                    with m.If(beat.last):           # too short: no checksum word
                        m.d.comb += self.dropped.eq(1)
                        m.d.sync += state.eq(_In.HEADER)
                    with m.Elif(k == last_k):
                        m.d.sync += state.eq(_In.CHECKSUM)
                with m.Case(_In.CHECKSUM):
                    with m.If(~beat.last):          # too long: no TLAST on the checksum word
                        m.d.sync += state.eq(_In.DRAIN)
                    with m.Elif(beat.data == check.crc):
                        m.d.sync += state.eq(_In.OFFER)
                    with m.Else():
                        m.d.comb += [self.dropped.eq(1), self.bad_checksum.eq(1)]
                        m.d.sync += state.eq(_In.HEADER)
                with m.Case(_In.DRAIN):
                    with m.If(beat.last):
                        m.d.comb += self.dropped.eq(1)
                        m.d.sync += state.eq(_In.HEADER)

        # The buffered frame -> the step payload (by the frame's mode; the rest 0).
        out = self.steps.payload
        for mode in (False, True):
            with m.If(traj == mode):
                for j, (field, idx) in enumerate(state_words(n, mode)):
                    m.d.comb += getattr(out, field)[idx].eq(buf[j])
        m.d.comb += [self.steps.valid.eq(state == _In.OFFER), self.seq.eq(seq),
                     self.mode.eq(traj), self.busy.eq(state != _In.HEADER)]
        with m.If(self.steps.valid & self.steps.ready):
            m.d.sync += state.eq(_In.HEADER)
        return m


class FrameOut(wiring.Component):
    """Results -> result frames (AXI4-Stream beats).

    Ports:
        result  In  stream result_layout(n) (ControlStep's result, the registers left out)
        seq     In  stream unsigned(SEQ_BITS): the seq of the result's state frame (in order)
        o       Out stream BEAT (m_axis): result_frame_length(n) = 1 + n + 3 + 1 words, the
                        last the checksum (a lib.crc Processor, `crc_unit`, over the words
                        as they go out)
    Timing: a result and its seq are taken together when no frame is being sent, then one
    word a cycle while o.ready (a frame of the Panda: 12 cycles); nothing is taken while a
    frame is out, so back-pressure on m_axis reaches ControlStep's result stream.
    """

    def __init__(self, n):
        self.n = n
        self.words = result_frame_length(n)
        #: the lib.crc Processor of the words sent (made here so a proof can name its register)
        self.crc_unit = CHECKSUM.create()
        super().__init__({"result": In(stream.Signature(result_layout(n))),
                          "seq": In(stream.Signature(unsigned(SEQ_BITS))),
                          "o": Out(stream.Signature(BEAT))})
        # the beat being sent, whether a frame is, and its words but the checksum (not ports;
        # made here so that a proof's k-induction can tie its reference to them)
        self.k = Signal(range(self.words + 1), name="k")
        self.sending = Signal(name="sending")
        self.frame = [Signal(WORD, name=f"word{j}") for j in range(self.words - 1)]

    def elaborate(self, platform):
        m = Module()
        m.submodules.checksum = check = self.crc_unit
        n, W = self.n, self.words
        frame, k, sending = self.frame, self.k, self.sending
        r = self.result.payload
        G = len(GROUP_NAMES)
        load = self.result.valid & self.seq.valid & ~sending
        m.d.comb += [self.result.ready.eq(load), self.seq.ready.eq(load)]
        with m.If(load):
            words = ([(RESULT_MAGIC << MAGIC_SHIFT) | self.seq.payload]
                     + [r.tau[i] for i in range(n)]
                     + [r.flags, r.cycles, r.updated | (r.expired << G) | (r.early << (G + 1))])
            m.d.sync += [w.eq(v) for w, v in zip(frame, words)]
            m.d.sync += [sending.eq(1), k.eq(0)]
        # The checksum word is the CRC of the words sent before it (the Processor's register
        # is updated the cycle after each one goes, so it is ready at k = W - 1).
        m.d.comb += [self.o.valid.eq(sending),
                     self.o.payload.data.eq(Mux(k == W - 1, check.crc, Array(frame)[k])),
                     self.o.payload.last.eq(k == W - 1),
                     check.start.eq(load), check.data.eq(self.o.payload.data),
                     check.valid.eq(self.o.valid & self.o.ready & (k != W - 1))]
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += k.eq(k + 1)
            with m.If(k == W - 1):
                m.d.sync += sending.eq(0)
        return m


def markdown(n) -> str:
    """The frame-format section of docs/REGISTERS.md for an arm with n joints."""
    def table(words):
        return "\n".join(f"| {j} | {w} |" for j, w in enumerate(words))
    host = ["header"] + [f"{f}[{i}]" for f, i in state_words(n, False)] + ["checksum"]
    traj = ["header"] + [f"{f}[{i}]" for f, i in state_words(n, True)] + ["checksum"]
    res = ["header"] + result_words(n) + ["checksum"]
    return "\n".join([
        "## Frames (AXI4-Stream, 32-bit words, TLAST on the last)",
        "",
        f"State frame header: `0x{STATE_MAGIC:04X} << 16 | seq` (seq: any 16-bit number, "
        "echoed in the result frame). With CONTROL.TRAJECTORY = 0 "
        f"({len(host)} words for n = {n}):",
        "", "| word | field |", "|---|---|", table(host), "",
        f"With CONTROL.TRAJECTORY = 1 ({len(traj)} words):",
        "", "| word | field |", "|---|---|", table(traj), "",
        f"Result frame header: `0x{RESULT_MAGIC:04X} << 16 | seq` ({len(res)} words):",
        "", "| word | field |", "|---|---|", table(res), "",
        "`groups`: bit g = matrix group g recomputed (" + ", ".join(GROUP_NAMES)
        + f"), bit {len(GROUP_NAMES)} expired, bit {len(GROUP_NAMES) + 1} early.",
        "`checksum`: CRC-32 (Ethernet parameters, as zlib.crc32) of the frame's words before "
        "it, each word least-significant byte first; the accelerator checks it on state frames "
        "and sends it on result frames (`hw.host.frames.checksum`).",
        "A state frame with a wrong magic, a wrong checksum or a TLAST before or after its "
        "checksum word is dropped whole (DROPPED_FRAMES counts it, STATUS.FRAME_ERROR is set); "
        "the next frame is read from its header on.", ""])
