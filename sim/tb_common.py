"""Helpers shared by the cocotb testbenches (sim/tb_dataflow.py, sim/tb_step.py, sim/tb_unit.py).

    vec = vectors()                 # the npz named by CORKI_VECTORS, as a dict
    seed = seed_from_env()          # CORKI_SEED (printed, so a failure can be replayed)
    signed(x, bits)                 # an unsigned bit field as a two's-complement integer
    await expect_no_result(dut, cycles, why)   # fail if the `result` stream offers anything
"""
import os

import numpy as np
from cocotb.triggers import ReadOnly, RisingEdge


def vectors():
    """The testbench's vectors: the npz file named by CORKI_VECTORS, as {key: array}."""
    v = np.load(os.environ["CORKI_VECTORS"])
    return {k: v[k] for k in v.files}


def signed(x, bits=32):
    """The low `bits` of x read as a two's-complement integer."""
    x &= (1 << bits) - 1
    return x - (1 << bits) if x >> (bits - 1) else x


async def expect_no_result(dut, cycles, why):
    """Hold result ready for `cycles` cycles and fail (`why`) if any result appears."""
    for _ in range(cycles):
        dut.result__ready.value = 1
        await ReadOnly()
        extra = int(dut.result__valid.value)
        await RisingEdge(dut.clk)
        assert not extra, why


def seed_from_env():
    """CORKI_SEED (default 1), printed so that the run can be replayed."""
    seed = int(os.environ.get("CORKI_SEED", "1"))
    print(f"CORKI_SEED={seed}")
    return seed


def pauses(rng, p):
    """A cocotbext-axi pause generator: pause each cycle with probability p (rng seeded)."""
    while True:
        yield rng.random() < p
