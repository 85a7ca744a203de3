"""Rounding fixed-point multiply-accumulate lane (the only multiplier of the dataflow units).

Computes, for a run of operations first .. last:

    result = sat( round( sum_k (+-a_k * b_k) << shl_k , shift ) )

exactly as golden.fixed.program.execute: exact 64-bit products, exact wide accumulation, one
round-half-up right shift, saturation to a signed 32-bit word with a `saturated` flag.

Ports (always-ready streams: the lane never stalls, its owner schedules it statically):
    op      In   a, b (signed 32), neg, shl, first, last, shift, dst (tag)
    result  Out  value (signed 32), saturated, dst       valid for the `last` op of a run

A constant lane (`const_only=True`) multiplies only by an immediate or 1: b fits IMM_BITS (25)
bits (golden.fixed.formats), so its product is two 25x18 DSP48E1 multiplies of b by the two
halves of a (17 low bits, 15 high bits) side by side, added: two DSP48E1 instead of four.

Timing: fully pipelined, one op per cycle; `result.valid` rises LATENCY cycles after the `last`
op was presented. Every multiplier input and output is registered (a 32x32 product maps to four
DSP48E1 with their input/output registers): no path holds more than one multiplier.

  cycle c     op presented                  -> registered (a, b)
  c+1         product a*b                   -> registered
  c+2         acc = (first ? 2^(s-1) : acc) +- (product << shl)   -> registered
  c+3         result = sat(acc >> s)           combinational from the accumulator

Round half up is floor((sum + 2^(s-1)) / 2^s): the half is the accumulator's start value, so the
rounding costs no add and no pipeline stage of its own (the arithmetic shift is wiring plus a
mux by s).
"""
from amaranth.hdl import Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.formats import IMM_BITS, WORD, WORD_MAX, WORD_MIN

LATENCY = 3
SHL_BITS = 7
SHIFT_BITS = 7


def op_layout(tag_bits):
    return data.StructLayout({"a": signed(WORD), "b": signed(WORD), "neg": 1,
                              "shl": unsigned(SHL_BITS), "first": 1, "last": 1,
                              "shift": unsigned(SHIFT_BITS), "dst": unsigned(tag_bits)})


def result_layout(tag_bits):
    return data.StructLayout({"value": signed(WORD), "saturated": 1, "dst": unsigned(tag_bits)})


class MacLane(wiring.Component):
    """See module docstring. acc_width: accumulator bits (>= 62 + max shl + log2(terms) + 2);
    const_only: a constant lane (b is an immediate or 1)."""

    def __init__(self, acc_width=100, tag_bits=8, const_only=False):
        self.acc_width = acc_width
        self.const_only = const_only
        super().__init__({
            "op": In(stream.Signature(op_layout(tag_bits), always_ready=True)),
            "result": Out(stream.Signature(result_layout(tag_bits), always_ready=True)),
        })

    def elaborate(self, platform):
        m = Module()
        W = self.acc_width
        op = self.op.payload

        # Stage 0: operand registers (DSP A/B registers).
        a0 = Signal(signed(WORD))
        b0 = Signal(signed(IMM_BITS if self.const_only else WORD))
        v0 = Signal()
        c0 = Signal.like(op)
        m.d.sync += [a0.eq(op.a), b0.eq(op.b), v0.eq(self.op.valid), c0.eq(op)]
        # Stage 1: the product (DSP M/P registers).
        prod = Signal(signed(2 * WORD))
        v1, c1 = Signal(), Signal.like(op)
        if self.const_only:     # two 25x18 multiplies: b by a's low 17 and high 15 bits
            a_lo, a_hi = a0[:17], a0[17:].as_signed()
            m.d.sync += prod.eq(a_lo * b0 + ((a_hi * b0) << 17))
        else:
            m.d.sync += prod.eq(a0 * b0)
        m.d.sync += [v1.eq(v0), c1.eq(c0)]
        # Stage 2: align the product to the statement's binary point and accumulate; a run
        # starts from the rounding half 2^(shift-1).
        acc = Signal(signed(W))
        v2, c2 = Signal(), Signal.like(op)
        aligned = (prod << c1.shl)[:W].as_signed()
        half = Mux(c1.shift == 0, 0, Const(1, signed(W)) << (c1.shift - 1)[:SHIFT_BITS])
        base = Mux(c1.first, half, acc)
        with m.If(v1):
            m.d.sync += acc.eq(Mux(c1.neg, base - aligned, base + aligned))
        m.d.sync += [v2.eq(v1 & c1.last), c2.eq(c1)]
        # Output: drop the fraction (floor) and saturate to the word.
        rounded = Signal(signed(W))
        m.d.comb += rounded.eq(acc >> c2.shift)
        hi, lo = rounded > WORD_MAX, rounded < WORD_MIN
        m.d.comb += [
            self.result.valid.eq(v2),
            self.result.payload.value.eq(Mux(hi, Const(WORD_MAX, signed(WORD)),
                                             Mux(lo, Const(WORD_MIN, signed(WORD)),
                                                 rounded[:WORD].as_signed()))),
            self.result.payload.saturated.eq(hi | lo),
            self.result.payload.dst.eq(c2.dst),
        ]
        return m
