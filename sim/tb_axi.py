"""cocotb testbench of the whole accelerator through its bus ports only (hw/host/top.py,
Verilog top corki_axi), with cocotbext-axi: AxiLiteMaster on s_axil_*, AxiStreamSource on
s_axis_*, AxiStreamSink on m_axis_*, random pauses on every channel.

Driven by environment variables (set by sim/host.py, which computes the model's answers):
    CORKI_VECTORS  npz: `config_addr`, `config_value` (register writes before the first
                   frame), `frames` (B, L) uint32 state-frame words (header first), `expect`
                   (B, W) the result frames' words, no checksum, the cycles word 0, `cycles_word`
                   (its index), `poll_addr` (registers read at random while frames flow),
                   `idle_addr` (a register written at random meanwhile: THRESHOLD, gate off),
                   `steps_lo`, `dropped`, `bus_errors`, `status`, `kp0` (offsets),
                   `unmapped`, `read_only` (offsets for the bad-input test), `frame_error_bit`,
                   `bus_error_bit`
    CORKI_SEED     seed of the pauses and of the bad-frame choices (printed)
    CORKI_PAUSE    probability that a channel pauses in a cycle
Tests: steps (configure, every frame in, every result frame out == model, in order, none lost
or duplicated, STEPS and CYCLES_LAST consistent, random register reads interleaved),
bad_input (unmapped -> DECERR, read-only -> SLVERR, partial strobes merge, each kind of
malformed frame dropped and counted with the next frame right, the counters consistent).
"""
import os
import random

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import RisingEdge, with_timeout
from cocotbext.axi import (AxiLiteBus, AxiLiteMaster, AxiResp, AxiStreamBus, AxiStreamFrame,
                           AxiStreamSink, AxiStreamSource)

from sim.tb_common import pauses, seed_from_env, vectors

OKAY, SLVERR, DECERR = int(AxiResp.OKAY), int(AxiResp.SLVERR), int(AxiResp.DECERR)
TIMEOUT_US = 20000000           # a hang fails the test instead of running forever


def to_bytes(words):
    return b"".join(int(w).to_bytes(4, "little") for w in words)


def to_words(data):
    return [int.from_bytes(data[k:k + 4], "little") for k in range(0, len(data), 4)]


async def setup(dut):
    """Clock, reset (aresetn low), the bus models with random pauses on every channel."""
    vec = vectors()
    seed = seed_from_env()
    rng = random.Random(seed)
    p = float(os.environ.get("CORKI_PAUSE", "0.3"))
    cocotb.start_soon(Clock(dut.aclk, 10, unit="ns").start())
    dut.aresetn.value = 0
    master = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axil"), dut.aclk, dut.aresetn,
                           reset_active_level=False)
    source = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis"), dut.aclk, dut.aresetn,
                             reset_active_level=False)
    sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis"), dut.aclk, dut.aresetn,
                         reset_active_level=False)
    for ch in (master.write_if.aw_channel, master.write_if.w_channel, master.write_if.b_channel,
               master.read_if.ar_channel, master.read_if.r_channel):
        ch.set_pause_generator(pauses(random.Random(rng.getrandbits(32)), p))
    source.set_pause_generator(pauses(random.Random(rng.getrandbits(32)), p))
    sink.set_pause_generator(pauses(random.Random(rng.getrandbits(32)), p))
    for _ in range(4):
        await RisingEdge(dut.aclk)
    dut.aresetn.value = 1
    for _ in range(2):
        await RisingEdge(dut.aclk)
    return vec, rng, master, source, sink


async def read(master, addr):
    r = await master.read(int(addr), 4)
    return int.from_bytes(r.data, "little"), int(r.resp)


async def write(master, addr, value, lanes=(0, 1, 2, 3)):
    lo, hi = min(lanes), max(lanes)
    r = await master.write(int(addr) + lo, int(value).to_bytes(4, "little")[lo:hi + 1])
    return int(r.resp)


async def configure(master, vec):
    for addr, value in zip(vec["config_addr"], vec["config_value"]):
        assert await write(master, addr, int(value)) == OKAY, f"config write {int(addr):#x}"


def opened(words, n):
    """A received result frame's words without its checksum (hw.host.frames.open_result: the
    length, magic and checksum must be right, or the test fails saying which)."""
    from hw.host.frames import open_result
    try:
        return open_result(words, n)
    except ValueError as e:
        raise AssertionError(f"{e}: {[hex(w) for w in words]}") from None


async def receive(sink, count, cycles_word):
    """`count` result frames -> (frames without their checksums (checked) and with the cycles
    word zeroed, their cycles words)."""
    got, cyc = [], []
    for _ in range(count):
        frame = await sink.recv()
        words = opened(to_words(bytes(frame.tdata)), cycles_word - 2)   # header, tau, flags
        cyc.append(words[cycles_word] if len(words) > cycles_word else None)
        if len(words) > cycles_word:
            words[cycles_word] = 0
        got.append(words)
    return got, cyc


@cocotb.test()
async def steps(dut):
    """Every frame through the bus, results == model, in order; register reads interleaved."""
    vec, rng, master, source, sink = await setup(dut)
    await configure(master, vec)
    frames = [[int(w) for w in row] for row in vec["frames"]]
    B, cw = len(frames), int(vec["cycles_word"])

    async def feed():
        for f in frames:
            await source.send(AxiStreamFrame(to_bytes(f)))

    async def poll():
        """Random register traffic beside the frames: reads of the status and counters, and
        writes of THRESHOLD (the gate is off in this test, so they change no result) read
        back."""
        while True:
            if rng.random() < 0.5:
                value = rng.getrandbits(32)
                assert await write(master, vec["idle_addr"], value) == OKAY
                back, resp = await read(master, vec["idle_addr"])
                assert (back, resp) == (value, OKAY), f"THRESHOLD {back:#x} != {value:#x}"
            else:
                _, resp = await read(master, int(rng.choice(list(vec["poll_addr"]))))
                assert resp == OKAY
    cocotb.start_soon(feed())
    poller = cocotb.start_soon(poll())
    got, cyc = await with_timeout(receive(sink, B, cw), TIMEOUT_US, "us")
    poller.cancel()
    bad = [f"frame {b}: rtl {g} model {[int(x) for x in e]}"
           for b, (g, e) in enumerate(zip(got, vec["expect"])) if g != [int(x) for x in e]]
    assert not bad, f"{len(bad)} mismatches:\n" + "\n".join(bad[:10])
    for _ in range(200):                    # nothing beyond the frames sent
        await RisingEdge(dut.aclk)
    assert sink.empty(), "a result frame beyond the number of states (duplicate)"
    lo, _ = await read(master, vec["steps_lo"])
    hi, _ = await read(master, int(vec["steps_lo"]) + 4)
    assert (hi << 32 | lo) == B, f"STEPS {hi << 32 | lo} for {B} frames"
    last, _ = await read(master, vec["cycles_last"])
    assert last == cyc[-1], f"CYCLES_LAST {last}, last result frame {cyc[-1]}"
    print(f"CORKI_STEPS frames={B} cycles_min={min(cyc)} cycles_max={max(cyc)}")


@cocotb.test()
async def bad_input(dut):
    """Bad bus input: the right response, a counter, and the next access right."""
    vec, rng, master, source, sink = await setup(dut)
    await configure(master, vec)
    errors = 0
    for addr in vec["unmapped"]:
        value, resp = await read(master, addr)
        assert (value, resp) == (0, DECERR), f"read {int(addr):#x}: {value:#x} {resp}"
        assert await write(master, addr, 0xFFFFFFFF) == DECERR
        errors += 2
    for addr in vec["read_only"]:
        before, _ = await read(master, addr)
        assert await write(master, addr, ~before & 0xFFFFFFFF) == SLVERR
        after, _ = await read(master, addr)
        assert after == before, f"read-only {int(addr):#x} changed"
        errors += 1
    n_errors, resp = await read(master, vec["bus_errors"])
    assert (n_errors, resp) == (errors, OKAY), f"BUS_ERRORS {n_errors} after {errors}"
    # partial strobes: byte lanes 1 and 2 of KP[0] change, 0 and 3 keep the configured value
    kp0 = int(vec["kp0"])
    old, _ = await read(master, kp0)
    assert await write(master, kp0, 0x00ABCD00, lanes=(1, 2)) == OKAY
    new, _ = await read(master, kp0)
    assert new == (old & 0xFF0000FF) | 0x00ABCD00, f"KP0 {new:#x} after a 2-byte write"
    assert await write(master, kp0, old) == OKAY
    # malformed frames, each followed by a good one whose result must be right
    good = [[int(w) for w in row] for row in vec["frames"]]
    expect = [[int(x) for x in e] for e in vec["expect"]]
    cw = int(vec["cycles_word"])
    bad_frames = [good[0][:-3],                             # too short
                  good[0] + [0x12345678, 0x9ABCDEF0],       # too long
                  [0xDEAD0000 | 1] + good[0][1:],           # wrong magic
                  good[0][:1],                              # a header alone
                  good[0][:-1] + [good[0][-1] ^ 1],         # a wrong checksum
                  [good[0][0]] + [good[0][1] ^ 1 << 7] + good[0][2:]]    # a flipped q bit
    k = 0
    for bad in bad_frames:
        await source.send(AxiStreamFrame(to_bytes(bad)))
        await source.send(AxiStreamFrame(to_bytes(good[k % len(good)])))
        (got,), _ = await with_timeout(receive(sink, 1, cw), TIMEOUT_US, "us")
        assert got == expect[k % len(good)], f"the frame after a malformed one: {got}"
        k += 1
    dropped, _ = await read(master, vec["dropped"])
    assert dropped == len(bad_frames), f"DROPPED_FRAMES {dropped} for {len(bad_frames)}"
    bad_sums, _ = await read(master, vec["checksum_errors"])     # the last two frames only
    assert bad_sums == 2, f"CHECKSUM_ERRORS {bad_sums} for 2 frames with a wrong checksum"
    status, _ = await read(master, vec["status"])
    fe, be = 1 << int(vec["frame_error_bit"]), 1 << int(vec["bus_error_bit"])
    assert status & fe and status & be, f"STATUS {status:#x}"
    assert await write(master, vec["status"], fe | be) == OKAY        # write 1 to clear
    status, _ = await read(master, vec["status"])
    assert not status & (fe | be), f"STATUS {status:#x} after clearing"


@cocotb.test()
async def driver(dut):
    """The host driver (hw/host/driver.py Corki) on the simulation backend: float gains and
    states in, torques out, the words equal the model's; out-of-range input refused before
    anything reaches the bus."""
    import numpy as np
    from golden.robot import load_robot
    from hw.host.driver import Corki
    from sim.axi_backend import CocotbBackend
    vec, rng, master, source, sink = await setup(dut)
    robot = load_robot(str(vec["robot"]))
    drv = Corki(robot, CocotbBackend(master, source, sink))
    await drv.configure(kp=float(vec["kp_si"]), kv=float(vec["kv_si"]),
                        damping=float(vec["damping_si"]))
    n = robot.n
    for b in range(len(vec["q_si"])):
        res = await drv.step(vec["q_si"][b], vec["dq_si"][b], vec["p_d_si"][b],
                             vec["R_d_si"][b], vec["dx_d_si"][b], vec["ddx_d_si"][b])
        want = [int(x) for x in vec["expect"][b]]
        got = [want[0]] + [int(w) & 0xFFFFFFFF for w in res.tau_words] + [res.flags]
        assert got == want[:2 + n], f"step {b}: driver {got} model {want[:2 + n]}"
    before = await drv.counters()
    for bad in (dict(kp=float("nan")), dict(damping=1.5), dict(threshold=-1.0)):
        try:
            await drv.configure(**bad)
        except ValueError:
            continue
        raise AssertionError(f"configure({bad}) was not refused")
    q = np.array(vec["q_si"][0], float)
    q[0] = float("inf")
    try:
        await drv.step(q, vec["dq_si"][0], vec["p_d_si"][0], vec["R_d_si"][0],
                       vec["dx_d_si"][0], vec["ddx_d_si"][0])
        raise AssertionError("a non-finite q was not refused")
    except ValueError:
        pass
    after = await drv.counters()
    assert after["steps"] == before["steps"] == len(vec["q_si"]), (before, after)
