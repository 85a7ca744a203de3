"""Runs the whole accelerator through its bus ports (sim/tb_axi.py on the Verilog top
corki_axi) and computes what it must answer: the model's result frames for state frames.

    res = run_axi("panda", words, sim="verilator", seed=1)      # words: sim.step.step_words
    res["fails"] == 0 -> every result frame equals the model's (the testbench asserts it)
"""
from __future__ import annotations

import numpy as np

from golden.fixed.taskspace import control_step as ts
from golden.robot import load_robot
from hw.build import verilog
from hw.host.frames import RESULT_MAGIC, STATE_MAGIC, groups_word, result_words, state_words
from sim.runner import run_testbench
from sim.step import factor_registers, model_step

TOP = "corki_axi"
MASK = (1 << 32) - 1


def state_frames(words, trajectory=False) -> np.ndarray:
    """Steps (sim.step.step_words) -> (B, L) state-frame words, header seq = step index."""
    B, n = words["q"].shape
    rows = []
    for b in range(B):
        row = [(STATE_MAGIC << 16) | (b & 0xFFFF)]
        for f, i in state_words(n, trajectory):
            row.append(int(np.asarray(words[f][b]).reshape(-1)[i]) & MASK)
        rows.append(row)
    return np.array(rows, dtype=np.uint64)


def result_frames(robot, words) -> np.ndarray:
    """The model's result frames for the steps (B, 1 + n + 3), the cycles word 0."""
    _, out = model_step(robot, words)
    B = len(out.tau)
    z = np.zeros(B, dtype=bool)
    expired = z if out.expired is None else out.expired
    early = z if out.early is None else out.early
    rows = [[(RESULT_MAGIC << 16) | (b & 0xFFFF)] + [int(x) & MASK for x in out.tau[b]]
            + [int(out.flags[b]), 0, groups_word(out.updated[b], expired[b], early[b])]
            for b in range(B)]
    return np.array(rows, dtype=np.uint64)


def config_writes(robot, regmap, words) -> list:
    """(offset, value) register writes that set the words' gains, damping and options."""
    opts = words.get("opts", ts.Options())
    reg = {r.name: r for r in regmap}
    ctl = reg["CONTROL"]
    control = ((1 << ctl.field("RUN").bit) | (int(opts.gate) << ctl.field("GATE").bit)
               | (int(bool(words.get("targets_from"))) << ctl.field("TRAJECTORY").bit)
               | (int(opts.gravity_free) << ctl.field("GRAVITY_FREE").bit)
               | (ts.LAWS.index(opts.law) << ctl.field("LAW").bit))
    out = [(reg["KP"].offset + 4 * k, int(words["kp"][k]) & MASK) for k in range(6)]
    out += [(reg["KV"].offset + 4 * k, int(words["kv"][k]) & MASK) for k in range(6)]
    out += [(reg["DAMPING"].offset, int(words["damping"]) & MASK),
            (reg["KN"].offset, opts.kn), (reg["RATE_LIMIT"].offset, opts.rate),
            (reg["THRESHOLD"].offset, opts.threshold)]
    out += [(reg["FACTORS"].offset + 4 * k, w)
            for k, w in enumerate(factor_registers(robot, opts))]
    return out + [(ctl.offset, control)]


def run_axi(robot_spec, words, sim="verilator", seed=1, tests="steps", ee_frame=None,
            pause=0.3, robot=None, floats=None) -> dict:
    """The bus testbench on `words` -> run_testbench's result dict (tests, fails, ...).
    floats: {q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping} the words came from (the
    `driver` test sends these through hw.host.driver.Corki)."""
    from hw.host.registers import register_map
    robot = robot or load_robot(robot_spec, ee_frame)
    if words.get("targets_from"):
        raise ValueError("run_axi sends host targets; a segment goes through the registers "
                         "(tests/test_host_top.py)")
    regmap = register_map(robot)
    reg = {r.name: r for r in regmap}
    addr, value = zip(*config_writes(robot, regmap, words))
    mapped = {w.offset for w in regmap.words()}
    unmapped = [a for a in (0x0FC, 0x300, 0xFFC) if a not in mapped]
    vec = dict(config_addr=np.array(addr, np.int64), config_value=np.array(value, np.int64),
               frames=state_frames(words), expect=result_frames(robot, words),
               cycles_word=np.int64(1 + len(result_words(robot.n)) - 2),
               poll_addr=np.array([reg[k].offset for k in ("STATUS", "CYCLES_MAX",
                                                          "DROPPED_FRAMES", "ID")], np.int64),
               steps_lo=np.int64(reg["STEPS"].offset),
               cycles_last=np.int64(reg["CYCLES_LAST"].offset),
               dropped=np.int64(reg["DROPPED_FRAMES"].offset),
               bus_errors=np.int64(reg["BUS_ERRORS"].offset),
               status=np.int64(reg["STATUS"].offset), kp0=np.int64(reg["KP"].offset),
               unmapped=np.array(unmapped, np.int64),
               read_only=np.array([reg[k].offset for k in ("ID", "STEPS", "CYCLES_LAST")],
                                  np.int64),
               frame_error_bit=np.int64(reg["STATUS"].field("FRAME_ERROR").bit),
               bus_error_bit=np.int64(reg["STATUS"].field("BUS_ERROR").bit))
    if floats is not None:
        vec.update({f"{k}_si": np.asarray(v, float) for k, v in floats.items()},
                   robot=np.array(str(robot_spec)))
    path = verilog(robot_spec, ee_frame, TOP)
    env = {"CORKI_SEED": str(seed), "CORKI_PAUSE": str(pause)}
    return run_testbench(sim, path, TOP, "sim.tb_axi", vec, env, tests, "axi")
