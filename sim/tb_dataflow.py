"""cocotb testbench of the whole dataflow chain (hw/dataflow/top.py) against the fixed model.

Driven by environment variables (set by sim/chain.py, which computes the model's answers):
    CORKI_VECTORS  npz: n, qf, dqf (B, n) int64 inputs; expected p R dx dJdq h flags link_R
                   link_p (int64) from golden.fixed.dataflow.top.run_dataflow
    CORKI_OUT      npz written with what the RTL produced (same keys + cycles, tb_cycles)
    CORKI_SEED     seed of the random gaps / back-pressure (printed)
    CORKI_STALL_IN, CORKI_STALL_OUT   probabilities of an input gap / output stall per cycle
Tests: timing (latency of one state alone, initiation interval of a burst), chain (every state,
random gaps and back-pressure: every output == model, none lost, duplicated or reordered,
per-link poses in the scratchpad == model), reset_mid_step (reset while a step is in flight,
checked: a state accepted without its result and the datapath busy; then a clean restart giving
exact results and no stale output).
"""
import os
import random

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.triggers import ReadOnly, RisingEdge

from hw.dataflow.top import POSE_WORDS, result_layout
from hw.dataflow.sequencer import states_layout
from sim.tb_common import HoldMonitor, expect_no_result, seed_from_env, signed, vectors

MASK32 = (1 << 32) - 1
OUTPUTS = ("p", "R", "dx", "dJdq", "h")


def pack_state(n, q, dq):
    lay = states_layout(n)
    word = 0
    for i in range(n):
        word |= (int(q[i]) & MASK32) << (lay["q"].offset + 32 * i)
        word |= (int(dq[i]) & MASK32) << (lay["dq"].offset + 32 * i)
    return word


def unpack_result(n, word):
    lay = result_layout(n)
    out = {}
    for name, field in lay:
        bits = (word >> field.offset) & ((1 << field.width) - 1)
        if name in ("flags", "cycles"):
            out[name] = bits
        else:
            k = field.width // 32
            out[name] = [signed(bits >> (32 * j)) for j in range(k)]
    return out


class Harness:
    """Drives the DUT's input stream with random gaps and its output with random stalls (seeded),
    one loop turn a clock cycle, recording acceptances and results with their cycles."""
    def __init__(self, dut, n, seed, stall_in=0.0, stall_out=0.0):
        self.dut, self.n = dut, n
        self.rng = random.Random(seed)
        self.stall_in, self.stall_out = stall_in, stall_out
        self.cycle = 0
        self.results = []          # (cycle, result dict)
        self.accepted = []         # cycle each state was accepted
        self.hold = HoldMonitor("result")   # the result port's stream contract (cycles too)

    async def start(self):
        cocotb.start_soon(Clock(self.dut.clk, 10, unit="ns").start())
        self.dut.states__valid.value = 0
        self.dut.result__ready.value = 0
        self.dut.pose_addr.value = 0
        await self.reset()

    async def reset(self, cycles=3):
        self.dut.rst.value = 1
        for _ in range(cycles):
            await RisingEdge(self.dut.clk)
        self.dut.rst.value = 0

    async def run(self, qf, dqf, expect, max_cycles):
        """Offer states with random gaps while taking results with random stalls, until
        `expect` results arrived or max_cycles passed. One loop turn = one clock cycle."""
        dut, n = self.dut, self.n
        idx, offering = 0, False
        for _ in range(max_cycles):
            # Drive this cycle.
            if not offering and idx < len(qf) and self.rng.random() >= self.stall_in:
                dut.states__payload.value = pack_state(n, qf[idx], dqf[idx])
                offering = True
            dut.states__valid.value = int(offering)
            out_ready = self.rng.random() >= self.stall_out
            dut.result__ready.value = int(out_ready)
            await ReadOnly()
            if offering and int(dut.states__ready.value):
                self.accepted.append(self.cycle)
                idx += 1
                offering = False
            valid = int(dut.result__valid.value)
            payload = dut.result__payload.value.to_unsigned() if valid else None
            self.hold.see(self.cycle, valid, payload, out_ready)
            if out_ready and valid:
                self.results.append((self.cycle, unpack_result(n, payload)))
            await RisingEdge(dut.clk)
            self.cycle += 1
            if len(self.results) >= expect:
                break
        dut.states__valid.value = 0
        dut.result__ready.value = 0

    async def read_poses(self):
        words = []
        for addr in range(2 * self.n):
            self.dut.pose_addr.value = addr
            await RisingEdge(self.dut.clk)
            await RisingEdge(self.dut.clk)
            await ReadOnly()
            raw = self.dut.pose_data.value.to_unsigned()
            words.append([signed(raw >> (32 * j)) for j in range(len(POSE_WORDS))])
            await RisingEdge(self.dut.clk)
        return words


def compare(got, vec, first=0):
    """Mismatch messages between RTL results (list of dicts, in order) and the model."""
    bad = []
    for b, r in enumerate(got):
        s = first + b
        for k in OUTPUTS:
            exp = [int(x) for x in np.asarray(vec[k][s]).ravel()]
            if r[k] != exp:
                bad.append(f"state {s} {k}: rtl {r[k]} model {exp}")
        if r["flags"] != int(vec["flags"][s]):
            bad.append(f"state {s} flags: rtl {r['flags']} model {int(vec['flags'][s])}")
    return bad


@cocotb.test()
async def timing(dut):
    """Latency of one state alone (input accepted -> result), II of a back-to-back burst."""
    vec = vectors()
    n = int(vec["n"])
    h = Harness(dut, n, seed_from_env())
    await h.start()
    await h.run(vec["qf"][:1], vec["dqf"][:1], 1, 20000)
    assert len(h.results) == 1, "no result for a single state"
    latency = h.results[0][0] - h.accepted[0]
    burst = min(8, len(vec["qf"]))
    h2 = Harness(dut, n, seed_from_env())
    h2.cycle = 0
    await h2.run(vec["qf"][:burst], vec["dqf"][:burst], burst, 20000 * burst)
    assert len(h2.results) == burst
    times = [c for c, _ in h2.results]
    ii = (times[-1] - times[0]) / (burst - 1) if burst > 1 else float("nan")
    hw_cycles = h.results[0][1]["cycles"]
    print(f"CORKI_TIMING latency={latency} hw_cycles={hw_cycles} ii={ii:.2f}")
    out = os.environ.get("CORKI_TIMING_OUT")
    if out:
        np.savez(out, latency=latency, hw_cycles=hw_cycles, ii=ii)
    bad = compare([r for _, r in h.results], vec) + compare([r for _, r in h2.results], vec)
    assert not bad, "\n".join(bad[:20])


@cocotb.test()
async def chain(dut):
    """Every state, random gaps and back-pressure: outputs == model, in order, none lost."""
    vec = vectors()
    n, B = int(vec["n"]), len(vec["qf"])
    h = Harness(dut, n, seed_from_env(), float(os.environ.get("CORKI_STALL_IN", "0.3")),
                float(os.environ.get("CORKI_STALL_OUT", "0.3")))
    await h.start()
    await h.run(vec["qf"], vec["dqf"], B, 3000 * (B + 2))
    got = [r for _, r in h.results]
    dut._log.info(f"the result stream held through {h.hold.checks} stalled cycles")
    if h.stall_out > 0 and B >= 8:          # the hold check ran (it is not vacuous)
        assert h.hold.checks, "no result was stalled: the stream-hold check did not run"
    # Nothing may arrive after the last expected result either.
    await expect_no_result(dut, 2000, "a result beyond the number of states (duplicate)")
    dut.result__ready.value = 0
    assert len(got) == B, f"{len(got)} results for {B} states"
    bad = compare(got, vec)
    # Scratchpad: bank b holds the poses of the last state with index parity b.
    poses = await h.read_poses()
    for bank in range(2):
        s = max(k for k in range(B) if k % 2 == bank) if B > bank else None
        if s is None:
            continue
        for link in range(n):
            exp = ([int(x) for x in vec["link_R"][s, link].ravel()]
                   + [int(x) for x in vec["link_p"][s, link]])
            if poses[bank * n + link] != exp:
                bad.append(f"scratchpad state {s} link {link}: {poses[bank * n + link]} != {exp}")
    out = os.environ.get("CORKI_OUT")
    if out:
        np.savez(out, **{k: np.array([r[k] for r in got], dtype=np.int64)
                         for k in OUTPUTS + ("flags", "cycles")},
                 tb_cycles=np.array([c for c, _ in h.results]) - np.array(h.accepted[:len(got)]))
    assert not bad, f"{len(bad)} mismatches:\n" + "\n".join(bad[:20])


@cocotb.test()
async def reset_mid_step(dut):
    """Reset while states are in flight, then restart: exact results, nothing stale."""
    vec = vectors()
    n = int(vec["n"])
    seed = seed_from_env()
    h = Harness(dut, n, seed)
    await h.start()
    k = min(3, len(vec["qf"]))
    await h.run(vec["qf"][:k], vec["dqf"][:k], 10 ** 9, 150)   # stops mid-step
    # The reset must hit a step in flight: a state accepted, its result not yet out, and the
    # datapath busy in the cycle the reset is applied.
    await ReadOnly()
    busy = int(dut.busy.value)
    await RisingEdge(dut.clk)
    assert h.accepted and len(h.results) < len(h.accepted) and busy, (
        f"no step in flight at the reset: {len(h.accepted)} accepted, {len(h.results)} results, "
        f"busy {busy}")
    await h.reset()
    h2 = Harness(dut, n, seed + 1, 0.2, 0.2)
    k2 = min(5, len(vec["qf"]))
    first = len(vec["qf"]) - k2
    await h2.run(vec["qf"][first:], vec["dqf"][first:], k2, 3000 * (k2 + 2))
    await expect_no_result(dut, 1500, "stale or duplicate result after reset")
    got = [r for _, r in h2.results]
    assert len(got) == k2
    bad = compare(got, vec, first=first)
    assert not bad, "\n".join(bad[:20])
