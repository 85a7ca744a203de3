"""AXI4-Stream framing (hw/host/frames.py) in amaranth.sim: state frames become steps word for
word in both modes, malformed frames (a wrong length, magic or checksum) are dropped whole and
counted while the next one is read correctly, result frames carry every field and their
checksum, and random stalls on both sides lose, duplicate or reorder nothing."""
import random
import zlib

import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.robot import load_robot
from hw.host import frames as fr
from hw.host.frames import (CHECKSUM, RESULT_MAGIC, STATE_MAGIC, FrameIn, FrameOut, checksum,
                            groups_word, result_frame_length, state_words)
from hw.taskspace.control_step import step_layout

SEED = 4242
MASK = (1 << 32) - 1


def state_frame(n, trajectory, seq, rng):
    """(beats [(data, last)], {(field, index): word}) of a random well-formed state frame."""
    words = {fi: rng.randrange(1 << 32) for fi in state_words(n, trajectory)}
    fields = {}
    for (f, i), w in words.items():
        fields.setdefault(f, []).append(w)
    data = fr.state_frame(seq, fields, n, trajectory)
    return [(d, int(j == len(data) - 1)) for j, d in enumerate(data)], words


def test_the_checksum_is_the_ethernet_crc_of_the_words_least_significant_byte_first():
    """hw.host.frames.checksum (zlib, what a host uses) == lib.crc's software model of the
    Processor the RTL instantiates, on random frames of every length used."""
    rng = random.Random(SEED + 9)
    for length in (1, 2, 11, 17, 27, 40):
        words = [rng.randrange(1 << 32) for _ in range(length)]
        want = zlib.crc32(b"".join(w.to_bytes(4, "little") for w in words))
        assert checksum(words) == CHECKSUM.compute(words) == want


def run_frame_in(n, frames, trajectory, stall_in, stall_out, seed, cycles=6000):
    """Drive FrameIn with `frames` (lists of beats) -> (steps [(seq, payload words)], drops,
    of which with a bad checksum)."""
    dut = FrameIn(n, step_layout(n))
    got, drops = [], [0, 0]
    rng = random.Random(seed)
    beats = [b for f in frames for b in f]

    async def source(ctx):
        ctx.set(dut.run, 1)
        ctx.set(dut.trajectory, int(trajectory))
        for d, last in beats:
            while rng.random() < stall_in:
                await ctx.tick()
            ctx.set(dut.i.payload.data, d)
            ctx.set(dut.i.payload.last, last)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        async for clk, rst, v, seq, dropped, bad in ctx.tick().sample(
                dut.steps.valid, dut.seq, dut.dropped, dut.bad_checksum):
            ready = rng.random() >= stall_out
            if v and ctx.get(dut.steps.ready):
                p = ctx.get(dut.steps.payload)
                got.append((seq, {(f, i): int(getattr(p, f)[i]) & MASK
                                  for f, i in state_words(n, trajectory)}))
            ctx.set(dut.steps.ready, int(ready))
            drops[0] += dropped
            drops[1] += bad

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source)
    sim.add_testbench(sink, background=True)
    sim.run_until(cycles * 1e-8)
    return got, drops[0], drops[1]


@pytest.mark.parametrize("arm", ["panda", "ur5"])
@pytest.mark.parametrize("trajectory", [False, True])
def test_state_frames_become_steps_word_for_word_under_stalls(arm, trajectory):
    n = load_robot(arm).n
    rng = random.Random(SEED)
    print(f"seed={SEED}")
    frames, want = [], []
    for seq in range(6):
        beats, words = state_frame(n, trajectory, seq, rng)
        frames.append(beats)
        want.append((seq, words))
    got, drops, bad = run_frame_in(n, frames, trajectory, 0.3, 0.5, SEED)
    assert drops == bad == 0
    assert got == want          # in order, none lost or duplicated


def test_malformed_frames_are_dropped_whole_and_the_next_frame_is_read():
    """Too short, without its checksum word, too long, a wrong magic, a lone header, a wrong
    checksum word, one bit of q or of the header flipped under the right frame's checksum:
    each dropped and counted once (the last three as bad checksums); the good frames between
    them arrive intact."""
    n = load_robot("panda").n
    rng = random.Random(SEED + 1)
    print(f"seed={SEED + 1}")
    good = [state_frame(n, False, s, rng) for s in range(4)]
    g0, g1, g2 = good[0][0], good[1][0], good[2][0]
    short = g1[:-3] + [(g1[-3][0], 1)]
    no_checksum = g1[:-2] + [(g1[-2][0], 1)]
    long = g2[:-1] + [(g2[-1][0], 0), (123, 0), (456, 1)]
    bad_magic = [((0x1234 << 16) | 9, 0)] + g0[1:]
    lone = [((STATE_MAGIC << 16) | 7, 1)]
    bad_sum = g2[:-1] + [(g2[-1][0] ^ 1 << rng.randrange(32), 1)]
    q_flip = g2[:1] + [(g2[1][0] ^ 1 << rng.randrange(32), 0)] + g2[2:]
    seq_flip = [(g2[0][0] ^ 1 << rng.randrange(16), 0)] + g2[1:]
    frames = [g0, short, good[3][0], no_checksum, long, bad_magic, lone, bad_sum, q_flip,
              seq_flip, g0]
    got, drops, bad = run_frame_in(n, frames, False, 0.2, 0.3, SEED + 1, cycles=9000)
    assert (drops, bad) == (8, 3)
    assert got == [(0, good[0][1]), (3, good[3][1]), (0, good[0][1])]


def test_result_frames_carry_every_field_under_back_pressure():
    robot = load_robot("panda")
    n = robot.n
    dut = FrameOut(n)
    rng = random.Random(SEED + 2)
    print(f"seed={SEED + 2}")
    results = [dict(tau=[rng.randrange(1 << 32) for _ in range(n)], flags=rng.randrange(256),
                    cycles=rng.randrange(1 << 32), updated=rng.randrange(8),
                    expired=rng.randrange(2), early=rng.randrange(2), seq=rng.randrange(1 << 16))
               for _ in range(5)]
    beats = []

    async def source(ctx):
        for r in results:
            for i in range(n):
                ctx.set(dut.result.payload.tau[i], r["tau"][i])
            for f in ("flags", "cycles", "updated", "expired", "early"):
                ctx.set(getattr(dut.result.payload, f), r[f])
            ctx.set(dut.seq.payload, r["seq"])
            ctx.set(dut.result.valid, 1)
            ctx.set(dut.seq.valid, 1)
            await ctx.tick().until(dut.result.ready)
            ctx.set(dut.result.valid, 0)
            ctx.set(dut.seq.valid, 0)

    async def sink(ctx):
        async for clk, rst, v, d, last in ctx.tick().sample(
                dut.o.valid, dut.o.payload.data, dut.o.payload.last):
            if v and ctx.get(dut.o.ready):
                beats.append((int(d), int(last)))
            ctx.set(dut.o.ready, int(rng.random() >= 0.4))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source)
    sim.add_testbench(sink, background=True)
    sim.run_until(3000e-8)
    W = result_frame_length(n)
    assert len(beats) == W * len(results)
    for k, r in enumerate(results):
        frame = beats[k * W:(k + 1) * W]
        assert [last for _, last in frame] == [0] * (W - 1) + [1]
        words = [d for d, _ in frame]
        assert words[0] == (RESULT_MAGIC << 16) | r["seq"]
        assert words[1:1 + n] == r["tau"]
        assert words[1 + n:-1] == [r["flags"], r["cycles"],
                                   groups_word(r["updated"], r["expired"], r["early"])]
        assert words[-1] == checksum(words[:-1])


def test_a_frame_keeps_the_mode_of_its_header_when_the_register_changes():
    """CONTROL.TRAJECTORY flips while a host-target frame is being read: the frame is still
    read as one (its length), and `mode` offered with it says so (the step's target source)."""
    n = load_robot("panda").n
    rng = random.Random(SEED + 3)
    beats, words = state_frame(n, False, 5, rng)
    dut = FrameIn(n, step_layout(n))
    got = []

    async def source(ctx):
        ctx.set(dut.run, 1)
        ctx.set(dut.trajectory, 0)
        for k, (d, last) in enumerate(beats):
            ctx.set(dut.i.payload.data, d)
            ctx.set(dut.i.payload.last, last)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.trajectory, 1)          # the host switches modes after the header
        ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        ctx.set(dut.steps.ready, 1)
        async for clk, rst, v, mode, seq in ctx.tick().sample(
                dut.steps.valid, dut.mode, dut.seq):
            if v:
                p = ctx.get(dut.steps.payload)
                got.append((int(mode), int(seq), {(f, i): int(getattr(p, f)[i]) & MASK
                                                  for f, i in state_words(n, False)}))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source)
    sim.add_testbench(sink, background=True)
    sim.run_until(200e-8)
    assert got == [(0, 5, words)]
