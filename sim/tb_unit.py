"""cocotb testbench of one dataflow unit (or the sin/cos unit) against the fixed model.

Environment (set by sim/units.py): CORKI_UNIT (the unit's port prefix in the
hw/datapath/unit_wrapper.py top), CORKI_UNIT_VECTORS npz with in_fields, out_fields (names), links
(K,), ins (K, len(in_fields)), exp (K, len(out_fields)) int64 from the model's unit trace, exp_links
(K,), mask, flags (K,) meta driven in, exp_flags (K,) the meta flags the model gives out;
CORKI_SEED, CORKI_STALL_IN, CORKI_STALL_OUT. Drives i with random gaps, takes o with random stalls;
every output item == the model's (words, link, mask passed through, flags), in order, none lost, and
none extra: after the last expected item the output is held ready for EXTRA_CYCLES cycles and any
further valid item fails.
"""
import os
import random

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.triggers import ReadOnly, RisingEdge

from hw.datapath.engine import payload_layout
from sim.tb_common import signed

EXTRA_CYCLES = 400        # > any unit's cycles for one item (the end effector's 73 + drain)


@cocotb.test()
async def unit_stream(dut):
    v = np.load(os.environ["CORKI_UNIT_VECTORS"])
    unit = os.environ["CORKI_UNIT"]
    i_valid, i_ready = getattr(dut, f"{unit}_i__valid"), getattr(dut, f"{unit}_i__ready")
    i_payload = getattr(dut, f"{unit}_i__payload")
    o_valid, o_ready = getattr(dut, f"{unit}_o__valid"), getattr(dut, f"{unit}_o__ready")
    o_payload = getattr(dut, f"{unit}_o__payload")
    in_fields, out_fields = [str(x) for x in v["in_fields"]], [str(x) for x in v["out_fields"]]
    links, ins, exp = v["links"], v["ins"], v["exp"]
    exp_links, mask, flags, exp_flags = v["exp_links"], v["mask"], v["flags"], v["exp_flags"]
    seed = int(os.environ.get("CORKI_SEED", "1"))
    print(f"CORKI_SEED={seed}")
    rng = random.Random(seed)
    p_in = float(os.environ.get("CORKI_STALL_IN", "0.3"))
    p_out = float(os.environ.get("CORKI_STALL_OUT", "0.3"))
    lin, lout = payload_layout(in_fields), payload_layout(out_fields)
    meta = lin["meta"].shape

    def pack(k):
        word = ((int(links[k]) << meta["link"].offset) | (int(mask[k]) << meta["mask"].offset)
                | (int(flags[k]) << meta["flags"].offset))
        for j, f in enumerate(in_fields):
            word |= (int(ins[k, j]) & 0xFFFFFFFF) << lin[f].offset
        return word

    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    i_valid.value = 0
    o_ready.value = 0
    dut.rst.value = 1
    for _ in range(3):
        await RisingEdge(dut.clk)
    dut.rst.value = 0
    got, idx, offering = [], 0, False
    for _ in range(400 * (len(links) + 4)):
        if not offering and idx < len(links) and rng.random() >= p_in:
            i_payload.value = pack(idx)
            offering = True
        i_valid.value = int(offering)
        ready = rng.random() >= p_out
        o_ready.value = int(ready)
        await ReadOnly()
        if offering and int(i_ready.value):
            idx += 1
            offering = False
        if ready and int(o_valid.value):
            word = o_payload.value.to_unsigned()
            m = word >> lout["meta"].offset
            got.append(({f: (m >> meta[f].offset) & ((1 << meta[f].width) - 1)
                         for f in ("link", "mask", "flags")},
                        [signed(word >> lout[f].offset) for f in out_fields]))
        await RisingEdge(dut.clk)
        if len(got) == len(links):
            break
    i_valid.value = 0
    assert len(got) == len(links), f"{len(got)} outputs for {len(links)} inputs"
    # Nothing may follow the last expected item.
    o_ready.value = 1
    for cycle in range(EXTRA_CYCLES):
        await ReadOnly()
        extra = int(o_valid.value)
        await RisingEdge(dut.clk)
        assert not extra, f"an output item beyond the {len(links)} expected ({cycle} cycles after)"
    bad = []
    for k, (m, vals) in enumerate(got):
        want = {"link": int(exp_links[k]), "mask": int(mask[k]), "flags": int(exp_flags[k])}
        if m != want:
            bad.append(f"item {k}: meta (rtl, model) {m} != {want}")
        diff = {f: (vals[j], int(exp[k, j])) for j, f in enumerate(out_fields)
                if vals[j] != int(exp[k, j])}
        if diff:
            bad.append(f"item {k} link {int(links[k])}: (rtl, model) {diff}")
    assert not bad, f"{len(bad)} mismatches:\n" + "\n".join(bad[:20])
