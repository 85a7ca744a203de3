"""cocotb testbench of one whole control step (hw/taskspace/control_step.py ControlStep) against the model.

Driven by environment variables (set by sim/step.py, which computes the model's answers):
    CORKI_VECTORS  npz: the step words `in_<field>` (B, k) int64, the configuration kp, kv
                   (6,), damping, law, kn, gravity_free, rate_limit, gate, threshold,
                   factors (the gate's impact-factor words) and factor_bits, the
                   payload maps (in_names / in_offsets / in_widths of the steps stream,
                   out_names / out_offsets / out_widths of the result stream), the expected
                   result fields `exp_<field>` (B, k) int64, and for the trajectory mode
                   `segment` (the packed segment's words, hw.taskspace.trajectory.
                   segment_layout order): loaded after every reset, then targets_from = 1
    CORKI_OUT      npz written with what the RTL produced (`<field>` (B, k), tb_cycles)
    CORKI_TIMING_OUT  npz with latency, hw_cycles, ii (timing test)
    CORKI_SEED     seed of the random gaps / back-pressure (printed)
    CORKI_STALL_IN, CORKI_STALL_OUT   probabilities of an input gap / output stall per cycle
    CORKI_SPACED   1: offer a step only after the previous result (steps test)
Tests: timing (latency of one step alone, II of a burst), steps (every step with random gaps
and back-pressure: every result field == model, none lost, duplicated or reordered),
reset_mid_step (reset while a step is in flight, asserted, then exact results, nothing stale).
"""
import os
import random

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.triggers import ReadOnly, RisingEdge

from sim.tb_common import HoldMonitor, expect_no_result, seed_from_env, signed, vectors

MAX_STEP_CYCLES = 5000          # generous bound per step: a step takes < 1,000 cycles


def _fields(vec, side):
    """[(name, offset, width, words)] of a payload map: field name -> its words' bits."""
    names = [str(x) for x in vec[f"{side}_names"]]
    return list(zip(names, vec[f"{side}_offsets"].tolist(), vec[f"{side}_widths"].tolist()))


def pack(vec, b):
    """Step b's words -> the steps payload integer."""
    word = 0
    for name, off, width in _fields(vec, "in"):
        field, k = name.rsplit(".", 1)
        word |= (int(vec[f"in_{field}"][b, int(k)]) & ((1 << width) - 1)) << off
    return word


def unpack(vec, raw):
    """Result payload integer -> {field: [ints]} (flags, cycles, updated, expired, early
    unsigned)."""
    out = {}
    for name, off, width in _fields(vec, "out"):
        field, k = name.rsplit(".", 1)
        bits = (raw >> off) & ((1 << width) - 1)
        value = (bits if field in ("flags", "cycles", "updated", "expired", "early")
                 else signed(bits, width))
        out.setdefault(field, []).append(value)
    return out


class Harness:
    """Drives the DUT's input stream with random gaps and its output with random stalls (seeded),
    one loop turn a clock cycle, recording acceptances and results with their cycles."""
    def __init__(self, dut, vec, seed, stall_in=0.0, stall_out=0.0, spaced=False):
        self.dut, self.vec = dut, vec
        self.spaced = spaced
        self.rng = random.Random(seed)
        self.stall_in, self.stall_out = stall_in, stall_out
        self.cycle = 0
        self.results = []          # (cycle, result dict)
        self.accepted = []         # cycle each step was accepted
        self.hold = HoldMonitor("result")   # ControlStep's result port's stream contract

    async def start(self):
        dut, vec = self.dut, self.vec
        cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
        dut.steps__valid.value = 0
        dut.result__ready.value = 0
        dut.segment__valid.value = 0
        dut.targets_from.value = 0          # host targets, unless a segment is loaded
        dut.kp.value = sum((int(k) & 0xFFFFFFFF) << (32 * j) for j, k in enumerate(vec["kp"]))
        dut.kv.value = sum((int(k) & 0xFFFFFFFF) << (32 * j) for j, k in enumerate(vec["kv"]))
        dut.damping.value = int(vec["damping"]) & 0xFFFFFFFF
        dut.law.value = int(vec["law"])
        dut.kn.value = int(vec["kn"]) & 0xFFFFFFFF
        dut.gravity_free.value = int(vec["gravity_free"])
        dut.rate_limit.value = int(vec["rate_limit"]) & 0xFFFFFFFF
        dut.gate.value = int(vec["gate"])
        dut.threshold.value = int(vec["threshold"]) & 0xFFFFFFFF
        fb = int(vec["factor_bits"])
        dut.factors.value = sum(int(w) << (fb * k) for k, w in enumerate(vec["factors"]))
        await self.reset()

    async def reset(self, cycles=3):
        self.dut.rst.value = 1
        for _ in range(cycles):
            await RisingEdge(self.dut.clk)
        self.dut.rst.value = 0
        if "segment" in self.vec:
            await self.load_segment()

    async def load_segment(self):
        """Trajectory mode: the packed segment on the `segment` stream (held until taken),
        then targets_from = 1 (a step's targets are the trajectory unit's at its tick)."""
        dut = self.dut
        dut.segment__payload.value = sum((int(w) & 0xFFFFFFFF) << (32 * k)
                                         for k, w in enumerate(self.vec["segment"]))
        dut.segment__valid.value = 1
        while True:
            await ReadOnly()
            taken = int(dut.segment__ready.value)
            await RisingEdge(dut.clk)
            if taken:
                break
        dut.segment__valid.value = 0
        dut.targets_from.value = 1

    async def run(self, steps, expect, max_cycles):
        """Offer steps (indices) with random gaps while taking results with random stalls,
        until `expect` results arrived or max_cycles passed. One loop turn = one cycle."""
        dut = self.dut
        idx, offering = 0, False
        for _ in range(max_cycles):
            free = not self.spaced or len(self.results) == idx
            if (not offering and idx < len(steps) and free
                    and self.rng.random() >= self.stall_in):
                dut.steps__payload.value = pack(self.vec, steps[idx])
                offering = True
            dut.steps__valid.value = int(offering)
            out_ready = self.rng.random() >= self.stall_out
            dut.result__ready.value = int(out_ready)
            await ReadOnly()
            if offering and int(dut.steps__ready.value):
                self.accepted.append(self.cycle)
                idx += 1
                offering = False
            valid = int(dut.result__valid.value)
            payload = dut.result__payload.value.to_unsigned() if valid else None
            self.hold.see(self.cycle, valid, payload, out_ready)
            if out_ready and valid:
                self.results.append((self.cycle, unpack(self.vec, payload)))
            await RisingEdge(dut.clk)
            self.cycle += 1
            if len(self.results) >= expect:
                break
        dut.steps__valid.value = 0
        dut.result__ready.value = 0


def compare(got, vec, steps):
    """Mismatch messages between RTL results (in order) and the model for those steps."""
    bad = []
    for r, s in zip(got, steps):
        for field, values in r.items():
            if field == "cycles":
                continue
            exp = [int(x) for x in np.asarray(vec[f"exp_{field}"][s]).ravel()]
            if values != exp:
                bad.append(f"step {s} {field}: rtl {values} model {exp}")
    return bad


@cocotb.test()
async def timing(dut):
    """Latency of one step alone (accepted -> result valid), II of a back-to-back burst."""
    vec = vectors()
    h = Harness(dut, vec, seed_from_env())
    await h.start()
    await h.run([0], 1, MAX_STEP_CYCLES)
    assert len(h.results) == 1, "no result for a single step"
    latency = h.results[0][0] - h.accepted[0]
    hw_cycles = h.results[0][1]["cycles"][0]
    assert hw_cycles == latency, f"cycles field {hw_cycles} != measured latency {latency}"
    burst = min(4, len(vec["in_q"]))
    h2 = Harness(dut, vec, seed_from_env())
    await h2.run(list(range(burst)), burst, MAX_STEP_CYCLES * burst)
    assert len(h2.results) == burst
    times = [c for c, _ in h2.results]
    ii = (times[-1] - times[0]) / (burst - 1) if burst > 1 else float("nan")
    print(f"CORKI_TIMING latency={latency} ii={ii:.2f}")
    out = os.environ.get("CORKI_TIMING_OUT")
    if out:
        np.savez(out, latency=latency, hw_cycles=hw_cycles, ii=ii)
    bad = compare([r for _, r in h.results], vec, [0])
    bad += compare([r for _, r in h2.results], vec, list(range(burst)))
    assert not bad, "\n".join(bad[:20])


@cocotb.test()
async def steps(dut):
    """Every step, random gaps and back-pressure: results == model, in order, none lost."""
    vec = vectors()
    B = len(vec["in_q"])
    h = Harness(dut, vec, seed_from_env(), float(os.environ.get("CORKI_STALL_IN", "0.3")),
                float(os.environ.get("CORKI_STALL_OUT", "0.3")),
                os.environ.get("CORKI_SPACED", "0") == "1")
    await h.start()
    await h.run(list(range(B)), B, MAX_STEP_CYCLES * (B + 2))
    got = [r for _, r in h.results]
    await expect_no_result(dut, 2000, "a result beyond the number of steps (duplicate)")
    assert len(got) == B, f"{len(got)} results for {B} steps"
    dut._log.info(f"the result stream held through {h.hold.checks} stalled cycles")
    if h.stall_out > 0 and B >= 8:          # the hold check ran (it is not vacuous)
        assert h.hold.checks, "no result was stalled: the stream-hold check did not run"
    out = os.environ.get("CORKI_OUT")
    if out:
        np.savez(out, **{f: np.array([r[f] for r in got], dtype=np.int64) for f in got[0]},
                 tb_cycles=np.array([c for c, _ in h.results])
                 - np.array(h.accepted[:len(got)]))
    bad = compare(got, vec, list(range(B)))
    assert not bad, f"{len(bad)} mismatches:\n" + "\n".join(bad[:20])


@cocotb.test()
async def reset_mid_step(dut):
    """Reset while a step is in flight (asserted), then restart: exact results, none stale."""
    vec = vectors()
    B = len(vec["in_q"])
    seed = seed_from_env()
    h = Harness(dut, vec, seed)
    await h.start()
    k = min(2, B)
    await h.run(list(range(k)), 10 ** 9, 300)            # stops mid-step
    assert h.accepted and not h.results, "no step in flight when the reset hits"
    assert int(dut.busy.value), "the design is idle when the reset hits"
    await h.reset()
    h2 = Harness(dut, vec, seed + 1, 0.2, 0.2)
    k2 = min(3, B)
    first = B - k2
    await h2.run(list(range(first, B)), k2, MAX_STEP_CYCLES * (k2 + 2))
    await expect_no_result(dut, 1500, "stale or duplicate result after reset")
    got = [r for _, r in h2.results]
    assert len(got) == k2, f"{len(got)} results for {k2} steps after reset"
    bad = compare(got, vec, list(range(first, B)))
    assert not bad, "\n".join(bad[:20])
