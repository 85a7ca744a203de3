"""cocotb testbench of the AXI4-Lite register slave (hw/host/axi_lite.py AxiLiteRegisters) on the
generated Verilog, driven by cocotbext-axi's AxiLiteMaster (bus prefix `axil_`: ports axil__*).

Driven by environment variables (set by tests/test_host_registers.py):
    CORKI_VECTORS  npz: per mapped word `offset`, `expect` (its value after reset with the In
                   ports driven as below), `kind` (0 rw, 1 ro, 2 w1c), `rw_mask`, `w1c_mask`;
                   `in_names` / `in_values` (hex strings): what to drive on the In ports;
                   `unmapped`: unmapped word offsets to probe; `steps`, `status`,
                   `bus_errors`, `segment_last`: offsets; `bus_error_bit`; `robot`: its
                   register map's Register.clamp gives what a limited register holds
    CORKI_SEED     seed of the pattern data and the pause generators (printed)
    CORKI_PAUSE    probability that a channel (AW, W, B, AR, R) pauses in a cycle
Tests: walk (every reset value; writable bits per byte lane with WSTRB; ro -> SLVERR and
unchanged; unmapped -> DECERR and 0; BUS_ERRORS counts the refusals, STATUS.BUS_ERROR w1c;
segment_commit pulses once per write of the last SEGMENT word, never for another),
steps_atomic (the high word read after the low word is the latched one although the counter
moved), concurrent (reads and writes in flight together: every answer right).
"""
import os
import random

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ReadOnly, RisingEdge
from cocotbext.axi import AxiLiteBus, AxiLiteMaster, AxiResp

from golden.robot import load_robot
from hw.host.registers import register_map
from sim.tb_common import pauses, seed_from_env, vectors

OKAY, SLVERR, DECERR = int(AxiResp.OKAY), int(AxiResp.SLVERR), int(AxiResp.DECERR)
RW, RO, W1C = 0, 1, 2
TIMEOUT_US = 2000               # a hung bus fails the test (the walk takes ~70 us at 100 MHz)


async def setup(dut):
    """Clock, In ports driven, reset, and a master with random pauses on every channel."""
    vec = vectors()
    seed = seed_from_env()
    rng = random.Random(seed)
    p = float(os.environ.get("CORKI_PAUSE", "0.3"))
    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    for name, value in zip(vec["in_names"], vec["in_values"]):
        getattr(dut, str(name)).value = int(str(value), 16)
    master = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "axil_"), dut.clk, dut.rst)
    for ch in (master.write_if.aw_channel, master.write_if.w_channel, master.write_if.b_channel,
               master.read_if.ar_channel, master.read_if.r_channel):
        ch.set_pause_generator(pauses(random.Random(rng.getrandbits(32)), p))
    dut.rst.value = 1
    for _ in range(4):
        await RisingEdge(dut.clk)
    dut.rst.value = 0
    for _ in range(2):
        await RisingEdge(dut.clk)
    return vec, rng, master


def clamps(vec):
    """offset -> the function a written word goes through (Register.clamp: KP, KV, KN and
    DAMPING saturate to their limits; the identity for the others)."""
    regmap = register_map(load_robot(str(vec["robot"])))
    return {w.offset: (lambda v, r=w.reg: r.clamp(v)[0]) for w in regmap.words()}


async def watch(dut, signal, cycles):
    """Record the cycles `signal` is high (sampled at each rising edge)."""
    cycle = 0
    while True:
        await RisingEdge(dut.clk)
        await ReadOnly()
        if int(signal.value):
            cycles.append(cycle)
        cycle += 1


async def read(master, addr):
    r = await master.read(int(addr), 4)
    return int.from_bytes(r.data, "little"), int(r.resp)


async def write(master, addr, value, lanes=(0, 1, 2, 3)):
    """Write the bytes of `value` in `lanes` (one contiguous run: WSTRB set for those)."""
    lo, hi = min(lanes), max(lanes)
    data = int(value).to_bytes(4, "little")[lo:hi + 1]
    r = await master.write(int(addr) + lo, data)
    return int(r.resp)


@cocotb.test(timeout_time=TIMEOUT_US, timeout_unit="us")
async def walk(dut):
    vec, rng, master = await setup(dut)
    words = list(zip(vec["offset"].tolist(), vec["expect"].tolist(), vec["kind"].tolist(),
                     vec["rw_mask"].tolist()))
    errors = 0
    commits = []                        # cycles with segment_commit high
    cocotb.start_soon(watch(dut, dut.segment_commit, commits))
    last = int(vec["segment_last"])
    clamp = clamps(vec)
    for off, expect, kind, _ in words:
        assert await read(master, off) == (expect, OKAY), f"reset value of 0x{off:03X}"
    for off, expect, kind, mask in words:
        if kind != RW:
            continue
        value = expect
        for lane in range(4):
            pattern = rng.getrandbits(32)
            assert await write(master, off, pattern, (lane,)) == OKAY
            keep = mask & (0xFF << 8 * lane)
            value = clamp[off]((value & ~keep) | (pattern & keep))
            assert await read(master, off) == (value, OKAY), f"0x{off:03X} lane {lane}"
        assert await write(master, off, 0xFFFFFFFF) == OKAY
        assert await read(master, off) == (clamp[off](mask), OKAY), f"0x{off:03X} all ones"
        assert await write(master, off, expect) == OKAY
        assert await read(master, off) == (expect, OKAY)
        if off == last:                 # 6 writes of the last SEGMENT word: 6 commits
            assert len(commits) == 6 and all(b - a > 1 for a, b in zip(commits, commits[1:]))
        else:
            assert len(commits) == (6 if off > last else 0), f"commit on 0x{off:03X}"
    for off, expect, kind, _ in words:
        if kind != RO:
            continue
        assert await write(master, off, ~expect & 0xFFFFFFFF) == SLVERR, f"0x{off:03X}"
        errors += 1
        if off != int(vec["bus_errors"]):
            assert await read(master, off) == (expect, OKAY), f"0x{off:03X} changed"
    for off in vec["unmapped"].tolist():
        assert await read(master, off) == (0, DECERR), f"read 0x{off:03X}"
        assert await write(master, off, 0xFFFFFFFF) == DECERR, f"write 0x{off:03X}"
        errors += 2
    assert await read(master, vec["bus_errors"]) == (errors, OKAY)
    bit = 1 << int(vec["bus_error_bit"])
    status = int(vec["status"])
    value, _ = await read(master, status)
    assert value & bit
    assert await write(master, status, bit) == OKAY
    value2, _ = await read(master, status)
    assert value2 == value & ~bit
    dut._log.info(f"walk: {len(words)} words, {len(vec['unmapped'])} unmapped, "
                  f"{errors} refusals counted")


@cocotb.test(timeout_time=TIMEOUT_US, timeout_unit="us")
async def steps_atomic(dut):
    vec, rng, master = await setup(dut)
    lo = int(vec["steps"])
    dut.steps.value = 0x00000001_FFFFFFFF
    assert await read(master, lo) == (0xFFFFFFFF, OKAY)
    dut.steps.value = 0x00000002_00000000                # the counter carries meanwhile
    for _ in range(5):
        await RisingEdge(dut.clk)
    assert await read(master, lo + 4) == (1, OKAY)         # the latched high word
    assert await read(master, lo) == (0, OKAY)
    assert await read(master, lo + 4) == (2, OKAY)


@cocotb.test(timeout_time=TIMEOUT_US, timeout_unit="us")
async def concurrent(dut):
    """Two writers and two readers at once (different registers): the master keeps several
    requests in flight (the next AW / W while a B waits), every answer right, none lost."""
    vec, rng, master = await setup(dut)
    rw = [(o, m) for o, k, m in zip(vec["offset"].tolist(), vec["kind"].tolist(),
                                     vec["rw_mask"].tolist()) if k == RW]
    ro = [(o, e) for o, e, k in zip(vec["offset"].tolist(), vec["expect"].tolist(),
                                     vec["kind"].tolist()) if k == RO]
    steps = int(vec["steps"])         # (two readers in any order: STEPS_HI's latch races)
    ro = [(o, e) for o, e in ro if o not in (int(vec["bus_errors"]), steps, steps + 4)]
    written = {}
    clamp = clamps(vec)

    async def writer(part):
        for off, mask in part:
            value = rng.getrandbits(32)
            assert await write(master, off, value) == OKAY
            written[off] = clamp[off](value & mask)

    async def reader(part):
        for _ in range(3):
            for off, expect in part:
                assert await read(master, off) == (expect, OKAY), f"0x{off:03X}"

    tasks = [cocotb.start_soon(writer(rw[0::2])), cocotb.start_soon(writer(rw[1::2])),
             cocotb.start_soon(reader(ro)), cocotb.start_soon(reader(ro[::-1]))]
    for t in tasks:
        await t
    assert len(written) == len(rw)
    for off, value in written.items():
        assert await read(master, off) == (value, OKAY), f"0x{off:03X}"
