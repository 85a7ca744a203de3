"""cocotb testbench of bad input through the bus ports of the Verilog top corki_axi (the setup,
the bus models and their random pauses are sim/tb_axi.py's): register words the driver would
refuse written raw over AXI4-Lite, state frames the driver would refuse sent raw over
AXI4-Stream, and what comes back recorded for tests/test_bad_input.py to judge.

Driven by environment variables (set by tests/test_bad_input.py):
    CORKI_VECTORS  npz: `config_addr`, `config_value` (register writes before the first
                   frame, responses must be OKAY), `pre_addr`, `pre_value` (B, K) register
                   writes before frame b (address -1: none), `frames` (B, L) uint32 state-frame
                   words (header first), `status` (the STATUS offset)
    CORKI_OUT      npz written: `frames` (B, W) the result frames' words, `statuses` (B,)
                   STATUS read after each result frame (then cleared), `status` their OR
Test: raw_frames (one frame at a time: its register writes, the frame, its result frame,
STATUS read and cleared).
"""
import os

import cocotb
import numpy as np
from cocotb.triggers import with_timeout
from cocotbext.axi import AxiStreamFrame

from sim.tb_axi import OKAY, configure, read, setup, to_bytes, to_words, write

TIMEOUT_US = 2000               # one step is a few microseconds: a hang fails the test


@cocotb.test()
async def raw_frames(dut):
    vec, rng, master, source, sink = await setup(dut)
    await configure(master, vec)
    frames = [[int(w) for w in row] for row in vec["frames"]]
    got, statuses = [], []
    for b, frame in enumerate(frames):
        for addr, value in zip(vec["pre_addr"][b], vec["pre_value"][b]):
            if addr >= 0:
                assert await write(master, int(addr), int(value)) == OKAY, f"{int(addr):#x}"
        await source.send(AxiStreamFrame(to_bytes(frame)))
        frame = await with_timeout(sink.recv(), TIMEOUT_US, "us")
        got.append(to_words(bytes(frame.tdata)))
        status, _ = await read(master, vec["status"])
        statuses.append(status)
        assert await write(master, vec["status"], 0xFFFFFFFF) == OKAY    # w1c: every bit
    np.savez(os.environ["CORKI_OUT"], frames=np.array(got, dtype=np.uint64),
             statuses=np.array(statuses, dtype=np.int64),
             status=np.int64(np.bitwise_or.reduce(statuses)))
