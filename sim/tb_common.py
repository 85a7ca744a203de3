"""Helpers shared by the cocotb testbenches (sim/tb_dataflow.py, sim/tb_step.py, sim/tb_unit.py).

    vec = vectors()                 # the npz named by CORKI_VECTORS, as a dict
    seed = seed_from_env()          # CORKI_SEED (printed, so a failure can be replayed)
    signed(x, bits)                 # an unsigned bit field as a two's-complement integer
    await expect_no_result(dut, cycles, why)   # fail if the `result` stream offers anything
    hold = HoldMonitor("result")   # hold.see(cycle, valid, payload, ready) once a cycle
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


class HoldMonitor:
    """The stream contract of an output seen from its sink, checked once a cycle: a payload
    offered and not taken is offered again the next cycle, unchanged. `checks` counts the
    stalled cycles it checked (a run whose stalls never met a result checked nothing)."""

    def __init__(self, name):
        self.name = name
        self.checks = 0
        self._stalled = None

    def see(self, cycle, valid, payload, ready):
        """One cycle's view (after ReadOnly): valid, the payload as an int (any when not
        valid), ready. Raises AssertionError if a stalled payload was withdrawn or changed."""
        payload = payload if valid else None
        if self._stalled is not None:
            if payload != self._stalled:
                what = "changed its payload" if valid else "dropped valid"
                raise AssertionError(f"cycle {cycle}: the {self.name} stream {what} "
                                     "while stalled")
            self.checks += 1
        self._stalled = payload if valid and not ready else None


def seed_from_env():
    """CORKI_SEED (default 1), printed so that the run can be replayed."""
    seed = int(os.environ.get("CORKI_SEED", "1"))
    print(f"CORKI_SEED={seed}")
    return seed


def pauses(rng, p):
    """A cocotbext-axi pause generator: pause each cycle with probability p (rng seeded)."""
    while True:
        yield rng.random() < p
