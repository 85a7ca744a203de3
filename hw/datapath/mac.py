"""Rounding fixed-point multiply-accumulate lane (the only multiplier of the program units).

Computes, for a run of operations first .. last:

    result = sat_w( round( sum_k (+-a_k * b_k) << shl_k , shift ) )

exactly as golden.fixed.datapath.program.execute: exact products, exact wide accumulation, one
round-half-up right shift, saturation to the signed width `sat_widths[op.sat]` of the
statement's format with a `saturated` flag. The dataflow units use 32-bit registers
(width=32, one saturation width); the task-space unit 48-bit ones and several widths.

Ports (always-ready streams: the lane never stalls, its owner schedules it statically):
    op      In   a, b (signed width), neg, shl, first, last, shift, sat, recip, dst (tag)
    result  Out  value (signed width), saturated, dst       valid for the `last` op of a run

`recip` marks a product by a reciprocal register (golden.fixed.datapath.program, "vr" terms): b
holds a mantissa (bits 0 .. MANT_FRAC) and a signed exponent above it; the lane multiplies by the
mantissa and rounds by shift - exponent (a left shift when negative). Such an op is alone in its
run.

A constant lane (`const_only=True`) multiplies only by an immediate or 1: b fits IMM_BITS (25)
bits (golden.fixed.datapath.formats), so its product is 25x18 DSP48E1 multiplies of b by 17-bit
limbs of a side by side, added: two DSP48E1 for a 32-bit a instead of four. A 48-bit full lane
is tiled the same way, 2 x 3 DSP48E1 instead of yosys' 3 x 3 (`tiled_product`).

Timing: fully pipelined, one op per cycle; `result.valid` rises LATENCY cycles after the `last`
op was presented. Every multiplier input and output is registered (a 32x32 product maps to four
DSP48E1 with their input/output registers): no path holds more than one multiplier.

  cycle c     op presented                  -> registered (a, b; for recip: shl, shift)
  c+1         product a*b                   -> registered
  c+2         acc = (first ? 2^(s-1) : acc) +- (product << shl)   -> registered
  c+3         result = sat(acc >> s)           combinational from the accumulator

Round half up is floor((sum + 2^(s-1)) / 2^s): the half is the accumulator's start value, so the
rounding costs no add and no pipeline stage of its own (the arithmetic shift is wiring plus a
mux by s).
"""
from amaranth.hdl import Cat, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import DSP_A_BITS, DSP_B_BITS, IMM_BITS, WORD, dsp_cost, dsp_pieces
from golden.fixed.datapath.reciprocal import MANT_FRAC

LATENCY = 3
SHL_BITS = 7
SHIFT_BITS = 7


def limbs(value, port):
    """[(offset, limb)] of a signed value for a `port`-bit signed multiplier input: unsigned
    limbs of port - 1 bits from the bottom, the top limb (at most `port` bits) signed, so that
    value == sum(limb << offset). golden.fixed.datapath.formats.dsp_pieces counts them."""
    out, k = [], 0
    while len(value) - k > port:
        out.append((k, value[k:k + port - 1]))
        k += port - 1
    return out + [(k, value[k:].as_signed())]


def tiled_product(a, b):
    """a * b in dsp_cost(len(a), len(b)) DSP48E1 (golden.fixed.datapath.formats). yosys'
    synth_xilinx (0.23, measured on this lane) cuts both operands of a * b into 18-bit pieces:
    4 DSP48E1 for 32 x 32, but 3 x 3 = 9 for 48 x 48 and 4 for 32 x 25. Here the product is
    written as shifted limb products that each fit one 25 x 18 multiplier, the operand that
    needs fewer limbs on the 25-bit port: 48 x 48 in 2 x 3 = 6, 32 x 25 in 2, 32 x 32 in 4.
    Within one limb of the first operand the second's limbs are summed low first in the
    DSP48E1 cascade's form, y_j = la * lb_j + (y_(j-1) >>> 17), the low 17 bits of each y_j
    being result bits: yosys packs those adds into the multipliers' post-adders (PCIN), so
    only the first operand's limbs (2 for 48 bits) meet in a fabric adder, in the same
    pipeline stage as the products. (A sum of all the shifted limb products instead: 187 LUT
    more in a 48-bit task-space lane, 66 in a constant one; yosys' own a * b: 41 more in a
    32-bit dataflow lane; yosys 0.23 synth_xilinx.)"""
    wa, wb = len(a), len(b)
    if dsp_cost(wa, wb) < dsp_pieces(wa, DSP_A_BITS) * dsp_pieces(wb, DSP_B_BITS):
        a, b = b, a
    total = None
    bl = limbs(b, DSP_B_BITS)
    for ka, la in limbs(a, DSP_A_BITS):
        # b's limbs low first: each product plus the last sum's bits above its low 17 (the
        # cascade's P = M + (PCIN >>> 17)); floor shifts, so the sum stays exact
        low, carry = [], None
        for j, (kb, lb) in enumerate(bl):
            y = la * lb if carry is None else la * lb + carry
            if j + 1 < len(bl):
                step = bl[j + 1][0] - kb
                low.append(y[:step])
                carry = y >> step
            else:
                low.append(y)
        part = Cat(*low[:-1], low[-1]).as_signed() if len(low) > 1 else low[0]
        term = part << ka
        total = term if total is None else total + term
    return total


def _bits(value: int) -> int:
    """Bits of an unsigned field holding 0 .. value."""
    return max(1, value.bit_length())


def sat_bits(widths) -> int:
    """Bits of the `sat` field that selects one of `widths`."""
    return max(1, (len(widths) - 1).bit_length())


def op_layout(tag_bits, width=WORD, widths=(WORD,)):
    return data.StructLayout({"a": signed(width), "b": signed(width), "neg": 1,
                              "shl": unsigned(SHL_BITS), "first": 1, "last": 1,
                              "shift": unsigned(SHIFT_BITS), "sat": unsigned(sat_bits(widths)),
                              "recip": 1, "dst": unsigned(tag_bits)})


def result_layout(tag_bits, width=WORD):
    return data.StructLayout({"value": signed(width), "saturated": 1, "dst": unsigned(tag_bits)})


class MacLane(wiring.Component):
    """One multiply-accumulate lane (module docstring: ports, timing). acc_width: accumulator
    bits (>= 2 width - 2 + max shl + log2(terms) + 2); width: operand and result bits;
    sat_widths: the saturation widths op.sat selects (each <= width); const_only: a constant
    lane (b is an immediate or 1, never a reciprocal); reciprocals: build the "vr" path."""

    def __init__(self, acc_width=100, tag_bits=8, const_only=False, width=WORD,
                 sat_widths=(WORD,), reciprocals=False, shift_range=None):
        self.acc_width = acc_width
        # (largest shl, smallest, largest shift) the ops reach (hw.datapath.schedule
        # Schedule.shift_ranges; None: the fields' whole range): the shifters span only that
        self.shl_max, self.shift_lo, self.shift_hi = shift_range or (
            (1 << SHL_BITS) - 1, 0, (1 << SHIFT_BITS) - 1)
        self.const_only = const_only
        self.reciprocals = reciprocals and not const_only
        self.width = width
        self.sat_widths = tuple(sat_widths)
        if max(self.sat_widths) > width:
            raise ValueError(f"saturation widths {self.sat_widths} exceed the lane's {width}")
        super().__init__({
            "op": In(stream.Signature(op_layout(tag_bits, width, self.sat_widths),
                                      always_ready=True)),
            "result": Out(stream.Signature(result_layout(tag_bits, width), always_ready=True)),
        })

    def elaborate(self, platform):
        m = Module()
        W, WD = self.acc_width, self.width
        op = self.op.payload

        # Stage 0: operand registers (DSP A/B registers). A reciprocal operand contributes its
        # mantissa; its exponent moves the rounding point (shift - exp, left when negative).
        a0 = Signal(signed(WD))
        b0 = Signal(signed(IMM_BITS if self.const_only else WD))
        v0 = Signal()
        c0 = Signal.like(op)
        m.d.sync += [a0.eq(op.a), v0.eq(self.op.valid), c0.eq(op)]
        if not self.reciprocals:
            m.d.sync += b0.eq(op.b)
        else:
            mant = op.b[:MANT_FRAC + 1]
            expo = op.b[MANT_FRAC + 1:].as_signed()
            eff = Signal(signed(SHIFT_BITS + 2))
            m.d.comb += eff.eq(op.shift - expo)
            m.d.sync += b0.eq(Mux(op.recip, Cat(mant, Const(0, 1)).as_signed(), op.b))
            with m.If(op.recip):
                m.d.sync += [c0.shift.eq(Mux(eff > 0, eff, 0)),
                             c0.shl.eq(Mux(eff < 0, -eff, 0))]
        # Stage 1: the product (DSP M/P registers).
        prod = Signal(signed(WD + b0.shape().width))
        v1, c1 = Signal(), Signal.like(op)
        m.d.sync += prod.eq(tiled_product(a0, b0))
        m.d.sync += [v1.eq(v0), c1.eq(c0)]
        # Stage 2: align the product to the statement's binary point and accumulate; a run
        # starts from the rounding half 2^(shift-1).
        acc = Signal(signed(W))
        v2, c2 = Signal(), Signal.like(op)
        aligned = (prod << c1.shl[:_bits(self.shl_max)])[:W].as_signed()
        lo, span = self.shift_lo, _bits(self.shift_hi - self.shift_lo)
        offset = (c1.shift - lo)[:span]                     # shift = lo + offset
        if lo >= 1:
            half = Const(1 << (lo - 1), signed(W)) << offset
        else:
            half = Mux(c1.shift == 0, 0, Const(1, signed(W)) << (c1.shift - 1)[:SHIFT_BITS])
        base = Mux(c1.first, half, acc)
        # base +- aligned in one carry chain: base + (aligned ^ neg...neg) + neg, the carry-in
        # `neg` entering as the low bit of 1 + neg below the sum (an add and a subtract behind
        # a multiplexer cost ~185 LUT more per 48-bit lane, yosys 0.23)
        flipped = Cat(c1.neg, aligned ^ c1.neg.replicate(W))
        with m.If(v1):
            m.d.sync += acc.eq((Cat(Const(1, 1), base) + flipped)[1:])
        m.d.sync += [v2.eq(v1 & c1.last), c2.eq(c1)]
        # Output: drop the fraction (floor) and saturate to the statement's width.
        rounded = Signal(signed(W))
        m.d.comb += rounded.eq((acc >> self.shift_lo) >> (c2.shift - self.shift_lo)[:span])
        value, saturated = Signal(signed(WD)), Signal()
        with m.Switch(c2.sat):
            for k, w in enumerate(self.sat_widths):
                with m.Case(k):
                    # it fits w bits iff its bits w-1 and up are all equal (a reduction,
                    # not a W-bit comparison: no carry chain on the operand path)
                    upper = rounded[w - 1:]
                    fits = upper.all() | ~upper.any()
                    hi, lo = ~rounded[-1] & ~fits, rounded[-1] & ~fits
                    m.d.comb += [
                        value.eq(Mux(hi, Const((1 << (w - 1)) - 1, signed(WD)),
                                     Mux(lo, Const(-(1 << (w - 1)), signed(WD)),
                                         rounded[:w].as_signed()))),
                        saturated.eq(hi | lo)]
        m.d.comb += [
            self.result.valid.eq(v2),
            self.result.payload.value.eq(value),
            self.result.payload.saturated.eq(saturated),
            self.result.payload.dst.eq(c2.dst),
        ]
        return m
