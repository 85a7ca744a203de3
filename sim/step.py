"""Python side of the whole-step testbench: model answers in, RTL answers out.

    res = run_step(robot_spec, words, sim="icarus", seed=1, tests="steps")

`words` are the fixed-point inputs of the control steps (`step_words`): q, dq (B, n) and the
targets p_d (B,3), R_d (B,9), dx_d, ddx_d (B,6), with the configuration kp, kv (6,) GAIN and
damping DAMPING ints. Builds (cached) the Verilog of hw.taskspace.ControlStep for the robot,
computes the bit-accurate model (golden.fixed.dataflow then golden.fixed.taskspace), runs
sim/tb_step.py under cocotb and returns {"tests", "fails", "results", "model" (TaskSpaceOut),
"dataflow" (run_dataflow's dict), "rtl": {field: (B, k) ints}, "timing": {latency, hw_cycles,
ii} when the timing test ran}.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from golden.fixed import taskspace as ts
from golden.fixed.dataflow import fixed_constants, quantize_states, run_dataflow
from golden.robot import load_robot
from sim.build import BUILD, verilog
from sim.runner import run_cocotb


def step_words(robot, q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping):
    """Float steps -> (fixed words dict, host flags (B,)) as the host would send them."""
    qf, dqf, host_flags = quantize_states(q, dq)
    B = len(qf)
    pd, Rd, dxd, ddxd, sat = ts.targets_fixed(p_d, R_d, dx_d, ddx_d, B)
    kpf, kvf = ts.gains_fixed(kp, kv, 1)
    from golden.fixed.formats import FLAG_OVERFLOW
    host_flags = host_flags | np.where(sat, FLAG_OVERFLOW, 0)
    return {"q": qf, "dq": dqf, "p_d": pd, "R_d": Rd.reshape(B, 9), "dx_d": dxd,
            "ddx_d": ddxd, "kp": kpf[0], "kv": kvf[0],
            "damping": int(ts.damping_fixed(damping, 1)[0])}, host_flags


def model_step(robot, words):
    """Bit-accurate model of ControlStep on `words` -> (dataflow dict, TaskSpaceOut)."""
    df = run_dataflow(fixed_constants(robot), words["q"], words["dq"])
    B = len(words["q"])
    out = ts.run_taskspace_fixed(robot, df, words["p_d"], words["R_d"].reshape(B, 3, 3),
                                 words["dx_d"], words["ddx_d"], words["kp"], words["kv"],
                                 words["damping"])
    return df, out


def payload_maps(robot, **options):
    """Bit maps of the steps and result payloads: {"in_names", "in_offsets", "in_widths",
    "out_names", ...}; a name is "<field>.<word index>"."""
    from hw.taskspace import ControlStep, step_layout
    top = ControlStep(fixed_constants(robot), **options)

    def walk(layout, prefix=""):
        for name, f in layout:
            shape = f.shape
            if isinstance(shape, type(layout)) and prefix == "" and name == "regs":
                for sub, g in shape:
                    yield f"{sub}.0", f.offset + g.offset, g.width
            elif hasattr(shape, "length"):
                w = shape.elem_shape.width
                for k in range(shape.length):
                    yield f"{name}.{k}", f.offset + k * w, w
            else:
                yield f"{name}.0", f.offset, f.width
    ins = list(walk(step_layout(robot.n)))
    outs = list(walk(top.result.payload.shape()))
    maps = {}
    for side, items in (("in", ins), ("out", outs)):
        maps[f"{side}_names"] = np.array([x[0] for x in items])
        maps[f"{side}_offsets"] = np.array([x[1] for x in items], dtype=np.int64)
        maps[f"{side}_widths"] = np.array([x[2] for x in items], dtype=np.int64)
    return maps, top.tsu


def expected_fields(tsu, out) -> dict:
    """The model's result fields as the RTL names them: tau, flags and every register."""
    exp = {"exp_tau": np.asarray(out.tau, np.int64), "exp_flags": out.flags[:, None]}
    for f in tsu.out_fields:
        exp[f"exp_{f}"] = np.asarray(out.regs[f], np.int64)[:, None]
    return exp


def run_step(robot_spec, words, sim="icarus", seed=1, tests="steps", ee_frame=None,
             stall_in=0.3, stall_out=0.3, robot=None, **options):
    robot = robot or load_robot(robot_spec, ee_frame)
    df, out = model_step(robot, words)
    maps, tsu = payload_maps(robot, **options)
    path = verilog(robot_spec, ee_frame, "step", **options)
    (BUILD / "vectors").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="step-", dir=BUILD / "vectors"))
    vec = work / "vectors.npz"
    B = len(words["q"])
    ins = {f"in_{k}": np.asarray(words[k], np.int64).reshape(B, -1)
           for k in ("q", "dq", "p_d", "R_d", "dx_d", "ddx_d")}
    np.savez(vec, **ins, **maps, **expected_fields(tsu, out),
             kp=np.asarray(words["kp"], np.int64), kv=np.asarray(words["kv"], np.int64),
             damping=np.int64(words["damping"]))
    env = {"CORKI_VECTORS": str(vec), "CORKI_OUT": str(work / "rtl.npz"),
           "CORKI_TIMING_OUT": str(work / "timing.npz"), "CORKI_SEED": str(seed),
           "CORKI_STALL_IN": str(stall_in), "CORKI_STALL_OUT": str(stall_out)}
    ntests, fails, results = run_cocotb(sim, path, "step", "sim.tb_step", env, testcase=tests)
    res = {"tests": ntests, "fails": fails, "results": results, "model": out, "dataflow": df,
           "tsu": tsu}
    if (work / "rtl.npz").exists():
        z = np.load(work / "rtl.npz")
        res["rtl"] = {k: z[k] for k in z.files}
    if (work / "timing.npz").exists():
        z = np.load(work / "timing.npz")
        res["timing"] = {k: float(z[k]) for k in z.files}
    return res


def mismatches(res) -> int:
    """Steps whose RTL result differs from the model in any field (all, if none came back)."""
    rtl, out = res.get("rtl"), res["model"]
    B = len(out.tau)
    if rtl is None or len(rtl.get("tau", [])) != B:
        return B
    exp = expected_fields(res["tsu"], out)
    bad = np.zeros(B, dtype=bool)
    for k, v in exp.items():
        bad |= (rtl[k[4:]].reshape(v.shape) != v).reshape(B, -1).any(axis=1)
    return int(bad.sum())
