"""The CPU baseline of the speed-up model: a TS-CTC step in C++ with Pinocchio, -O3, timed.

    python -m golden.cpu_baseline [--robot panda] [--steps 10000] [--seed 1]     (make bench)

Compiles golden/cpu/tsctc_step.cpp against the headers and libraries of the `pin` wheel
(Eigen from cmeel-eigen, the URDF headers from cmeel-urdfdom-headers) into build/cpu/, runs
it on seeded random states of the robot (the same reduced chain as golden.robot: the locked
joints are passed to it), checks its torques against golden.tsctc.control (law "paper",
Kn 0), and reports the median and 99th percentile of the per-step time. Beside it: the same
step from Python through Pinocchio's bindings, and the golden model (one state per call).
"""
from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "golden" / "cpu" / "tsctc_step.cpp"
BUILD = ROOT / "build" / "cpu"
# Pinocchio's own interface definitions (its CMake config): the joint variant needs them.
DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
           "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "PINOCCHIO_WITH_URDFDOM",
           "PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3",
           "PINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0",
           "PINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0")
LIBS = ("pinocchio_parsers", "pinocchio_default", "urdfdom_model", "console_bridge",
        "tinyxml2", "boost_filesystem", "boost_serialization")
CXXFLAGS = ("-O3", "-DNDEBUG", "-std=c++17")
KP, KV, DAMPING = 400.0, 40.0, 0.01


def prefix() -> Path:
    """The cmeel prefix the `pin` wheel installs its headers and libraries under."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"


def build() -> Path:
    """Compile (once per source and flags) -> the executable."""
    p = prefix()
    key = hashlib.sha256(SOURCE.read_bytes() + " ".join(CXXFLAGS + DEFINES).encode()
                         ).hexdigest()[:12]
    exe = BUILD / f"tsctc_step-{key}"
    if exe.exists():
        return exe
    if not (p / "include" / "eigen3").exists():
        raise RuntimeError(f"Eigen's headers are not under {p / 'include'}: pip install "
                           "cmeel-eigen")
    BUILD.mkdir(parents=True, exist_ok=True)
    cmd = (["g++", *CXXFLAGS, *(f"-D{d}" for d in DEFINES), f"-I{p / 'include'}",
            f"-I{p / 'include' / 'eigen3'}", f"-I{p / 'include' / 'urdfdom_headers'}",
            str(SOURCE), "-o", str(exe), f"-L{p / 'lib'}", f"-Wl,-rpath,{p / 'lib'}"]
           + [f"-l{x}" for x in LIBS])
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"compiling {SOURCE.name} failed:\n{out.stderr[-3000:]}")
    return exe


def states(robot, count, seed):
    """Seeded states and targets near the end effector (kp, kv, damping: the defaults)."""
    from golden.tsctc import terms
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(count, rng, dq_scale=0.5)
    t = terms(robot, q, dq)
    return dict(q=q, dq=dq, p_d=t.p + rng.normal(0, 0.01, (count, 3)), R_d=t.R, dx_d=t.dx,
                ddx_d=rng.normal(0, 0.1, (count, 6)))


def run_cpp(robot, s) -> tuple:
    """The C++ step on states `s` -> (tau (B, n), per-step ns (B,))."""
    exe = build()
    B, n = len(s["q"]), robot.n
    rows = np.concatenate([s["q"], s["dq"], s["p_d"], s["R_d"].reshape(B, 9), s["dx_d"],
                           s["ddx_d"], np.tile([KP, KV, DAMPING], (B, 1))], axis=1)
    BUILD.mkdir(parents=True, exist_ok=True)
    src, dst = BUILD / "states.bin", BUILD / "out.bin"
    src.write_bytes(np.array([B, n], np.int64).tobytes() + rows.astype(np.float64).tobytes())
    cmd = [str(exe), str(robot.urdf), robot.ee_frame, str(src), str(dst), *robot.locked_joints]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"tsctc_step failed: {out.stderr.strip()}")
    raw = np.frombuffer(dst.read_bytes(), np.float64)
    return raw[:B * n].reshape(B, n), raw[B * n:]


def python_pinocchio_ns(robot, s, count=2000) -> np.ndarray:
    """The same step through Pinocchio's Python bindings, per-step ns."""
    import pinocchio as pin
    model = robot.pinocchio_model()
    data = model.createData()
    ee = model.getFrameId(robot.ee_frame)
    times = []
    for b in range(min(count, len(s["q"]))):
        q, dq = s["q"][b], s["dq"][b]
        t0 = time.perf_counter_ns()
        pin.forwardKinematics(model, data, q, dq, np.zeros(robot.n))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, ee, pin.LOCAL_WORLD_ALIGNED)
        dJdq = pin.getFrameClassicalAcceleration(model, data, ee,
                                                 pin.LOCAL_WORLD_ALIGNED).vector
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, dq)
        MinvJt = np.linalg.solve(M, J.T)
        A = J @ MinvJt + DAMPING ** 2 * np.eye(6)
        Lam = np.linalg.inv(A)
        hx = Lam @ (MinvJt.T @ h - dJdq)
        X = data.oMf[ee]
        eo = 0.5 * sum(np.cross(X.rotation[:, i], s["R_d"][b][:, i]) for i in range(3))
        e = np.concatenate([s["p_d"][b] - X.translation, eo])
        de = s["dx_d"][b] - J @ dq
        tau = J.T @ (Lam @ (s["ddx_d"][b] + KP * e + KV * de) + hx)
        times.append(time.perf_counter_ns() - t0)
    assert np.all(np.isfinite(tau))
    return np.array(times, float)


def golden_ns(robot, s, count=500) -> np.ndarray:
    """golden.tsctc.control, one state per call (NumPy), per-step ns."""
    from golden.tsctc import control
    times = []
    for b in range(min(count, len(s["q"]))):
        t0 = time.perf_counter_ns()
        control(robot, s["q"][b], s["dq"][b], s["p_d"][b], s["R_d"][b], s["dx_d"][b],
                s["ddx_d"][b], KP, KV, DAMPING)
        times.append(time.perf_counter_ns() - t0)
    return np.array(times, float)


def measure(robot, steps=10_000, seed=1) -> dict:
    """{name: (median us, p99 us, steps)} plus the C++ torques' error against the golden."""
    from golden.tsctc import control
    s = states(robot, steps, seed)
    tau, ns = run_cpp(robot, s)
    ref = control(robot, s["q"], s["dq"], s["p_d"], s["R_d"], s["dx_d"], s["ddx_d"], KP, KV,
                  DAMPING)
    err = float(np.abs(tau - ref).max())
    scale = float(np.abs(ref).max())
    if not err <= 1e-9 * max(scale, 1.0):
        raise AssertionError(f"the C++ step differs from golden.tsctc.control by {err} N m")

    def stat(x):
        return (float(np.median(x)) / 1e3, float(np.percentile(x, 99)) / 1e3, len(x))
    return {"C++ Pinocchio, -O3": stat(ns), "Python + Pinocchio bindings":
            stat(python_pinocchio_ns(robot, s)), "golden model (NumPy), one state per call":
            stat(golden_ns(robot, s)), "tau_error_Nm": err}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m golden.cpu_baseline", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    from golden.robot import load_robot
    robot = load_robot(args.robot)
    print(f"seed={args.seed} robot={robot.name} steps={args.steps}")
    res = measure(robot, args.steps, args.seed)
    for name, v in res.items():
        if name != "tau_error_Nm":
            print(f"{name:45s} median {v[0]:8.2f} us  p99 {v[1]:8.2f} us  ({v[2]} steps)")
    print(f"C++ torques vs golden.tsctc.control: max |difference| {res['tau_error_Nm']:.2e} N m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
