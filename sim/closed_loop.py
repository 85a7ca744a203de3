"""Closed loop: trajectory segments -> the controller -> a simulated robot (MuJoCo), at 1 kHz.

    python -m sim.closed_loop --robot NAME_OR_URDF --segments SEG.npz [--ee-frame F]
        [--q0 Q0,...] --controller golden|fixed|rtl [--sim verilator|icarus]
        [--plant exact|mismatch] [--gate on|off] [--threshold T] [--law paper|joint-bias]
        [--kp KP --kv KV] [--kn KN] [--damping D] [--rate-limit NM_PER_STEP] [--rate HZ]
        [--hold S] [--seed N --pause P] --out OUT.npz

Each control tick k (t = k / rate) the active segment (the last one whose t0 <= t; the last
segment holds its final pose once it ends) gives the targets, the controller turns the
plant's (q, dq) into tau, and the plant (sim/plant.py: RK4, tau held for the period) moves.
The episode starts at rest at q0 (default: golden.robot.Robot.q_home, the middle of every
joint's range) and runs until the last segment ends, plus --hold seconds.

Controllers:
    golden  the float TS-CTC (golden.tsctc.control, clamped; the float segment), no gate
    fixed   the bit-accurate model of the accelerator, one step per call with the state the
            RTL keeps between steps (gate, reused matrices, last tau), targets from the
            trajectory unit's model
    rtl     the Verilog top corki_axi in cocotb (sim/tb_closed_loop.py): the host driver
            (hw/host/driver.py) loads each segment into the trajectory unit and sends
            (q, dq, tick) frames over AXI4-Stream; bit-exact with `fixed` on the same episode

OUT.npz: t (K,), q, dq, tau (K, n), p, p_d (K, 3), R, R_d (K, 3, 3), flags (K,), cycles (K,)
(the accelerator's CYCLES word: rtl only, 0 for golden and fixed), updated (K, 3) bool
(J, M, Lambda recomputed). Printed: tracking RMSE and max error (position mm, orientation
mrad), the fraction of updates skipped per matrix group, the flags raised.
A bad file, shape, value or option gives one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from golden.fixed.datapath import formats
from golden.fixed.taskspace.gate import GROUP_NAMES

CONTROLLERS = ("golden", "fixed", "rtl")
FLAG_NAMES = {getattr(formats, k): k[len("FLAG_"):].lower() for k in dir(formats)
              if k.startswith("FLAG_") and k != "FLAG_BITS"}
TOP = "corki_axi"


@dataclass
class Episode:
    """One closed-loop run's settings (the command line's options, SI units)."""
    robot: str
    segments: np.ndarray            # (S, golden.trajectory.WIDTH) flat segments
    controller: str = "fixed"
    ee_frame: str = None
    q0: np.ndarray = None           # None: the robot's q_home
    plant: str = "exact"
    gate: bool = False
    threshold: float = 0.0
    law: str = "paper"
    kp: float = 400.0
    kv: float = 40.0
    kn: float = 0.0
    damping: float = 0.01
    rate_limit: float = None        # N m per step, None: off
    rate: float = 1000.0            # control rate, Hz
    hold: float = 0.0               # s after the last segment's end
    sim: str = "verilator"          # rtl: the simulator
    seed: int = 1                   # rtl: seed of the bus pauses (printed by the testbench)
    pause: float = 0.0              # rtl: probability that a bus channel pauses in a cycle

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    def segment_list(self):
        from golden.trajectory import Segment
        return [Segment.from_array(row) for row in np.atleast_2d(self.segments)]

    def ticks(self) -> int:
        """Number of control steps: through the last segment's end, plus the hold."""
        end = max(s.t_end for s in self.segment_list()) + self.hold
        return int(np.floor(end / self.period + 1e-9)) + 1


@dataclass
class StepOut:
    """What one controller step returns: tau (n,) N m as applied, flags, cycles, updated
    (bool per group), the targets it used (p_d (3,), R_d (3, 3))."""
    tau: np.ndarray
    flags: int
    cycles: int
    updated: tuple
    p_d: np.ndarray
    R_d: np.ndarray


def active_segment(starts, t) -> int:
    """Index of the segment that drives time t: the last one started by t (else the first)."""
    return max(int(np.searchsorted(starts, t + 1e-12, side="right")) - 1, 0)


class GoldenController:
    """golden.tsctc.control in float, clamped to the effort limits and (if set) rate limited;
    targets from the float segment (before its start: its start pose at rest)."""

    def __init__(self, robot, ep: Episode):
        if ep.gate:
            raise ValueError("the gate exists in the fixed model and the RTL: use "
                             "--controller fixed or rtl with --gate on")
        self.robot, self.ep, self.last = robot, ep, np.zeros(robot.n)
        self.segments = ep.segment_list()
        self.segment = None

    def add_segment(self, seg) -> int:
        """Append a golden.trajectory.Segment (a plan made during the episode) -> its index."""
        self.segments.append(seg)
        return len(self.segments) - 1

    async def load(self, i):
        self.segment = self.segments[i]

    def setpoint(self, k):
        """(p_d, R_d, dx_d, ddx_d) of the loaded segment at tick k (its start pose at rest
        before its start)."""
        seg, t = self.segment, k * self.ep.period
        sp = seg.evaluate(max(t, seg.t0))
        dx, ddx = (sp.dx[0], sp.ddx[0]) if t >= seg.t0 else (np.zeros(6), np.zeros(6))
        return sp.p[0], sp.R[0], dx, ddx

    async def step(self, q, dq, k) -> StepOut:
        from golden.tsctc import control
        ep, target = self.ep, self.setpoint(k)
        tau = control(self.robot, q, dq, *target, ep.kp, ep.kv, ep.damping, ep.kn, ep.law)
        return self.finish(tau, target)

    def finish(self, tau, target) -> StepOut:
        """What follows the control law: the clamp and the rate limit, with their flags."""
        from golden.tsctc import clamp_torque
        ep = self.ep
        tau, clamped = clamp_torque(self.robot, tau)
        flags = formats.FLAG_TAU_CLAMPED if clamped else 0
        if ep.rate_limit is not None:
            limited = np.clip(tau, self.last - ep.rate_limit, self.last + ep.rate_limit)
            flags |= formats.FLAG_RATE_LIMITED if np.any(limited != tau) else 0
            tau = limited
        self.last = tau
        return StepOut(tau, int(flags), 0, (True,) * len(GROUP_NAMES), target[0], target[1])


class FixedController:
    """The accelerator's bit-accurate model one step per call: the same words the driver
    sends (sim.step.step_words), the state the RTL keeps between steps (Carry), targets from
    the trajectory unit's model at each tick."""

    def __init__(self, robot, ep: Episode):
        from golden.fixed.taskspace.control_step import Carry
        from golden.fixed.taskspace.trajectory import pack_segment
        self.robot, self.ep = robot, ep
        self.packed = [pack_segment(s, ep.period) for s in ep.segment_list()]
        self.carry = Carry(robot.n)
        self.segment = None

    def add_segment(self, seg) -> int:
        """Append a golden.trajectory.Segment (packed as the host would) -> its index."""
        from golden.fixed.taskspace.trajectory import pack_segment
        self.packed.append(pack_segment(seg, self.ep.period))
        return len(self.packed) - 1

    async def load(self, i):
        self.segment = self.packed[i]

    async def step(self, q, dq, k) -> StepOut:
        from golden.fixed.taskspace.trajectory import evaluate_fixed
        from sim.step import model_step, step_words, with_trajectory
        ep = self.ep
        words, host = step_words(self.robot, q[None], dq[None], np.zeros((1, 3)), np.eye(3)[None],
                                 np.zeros((1, 6)), np.zeros((1, 6)), ep.kp, ep.kv, ep.damping,
                                 ep.law, ep.kn, False, ep.rate_limit, ep.gate, ep.threshold)
        if host[0]:
            raise ValueError(f"tick {k}: q or dq is outside its word's range")
        _, out = model_step(self.robot, with_trajectory(words, self.segment, [k]), self.carry)
        sp = evaluate_fixed(self.segment, [k]).si()
        updated = tuple(bool(out.updated[0] >> g & 1) for g in range(len(GROUP_NAMES)))
        return StepOut(out.tau[0] * formats.TORQUE.lsb, int(out.flags[0]), 0, updated,
                       sp.p[0], sp.R[0])


class DriverController:
    """The accelerator through the host driver (hw.host.driver.Corki) on any backend: each
    segment into the trajectory unit, one (q, dq, tick) frame per step."""

    def __init__(self, driver, ep: Episode):
        from golden.fixed.taskspace.trajectory import pack_segment
        self.driver, self.ep = driver, ep
        self.packed = [pack_segment(s, ep.period) for s in ep.segment_list()]
        self.segment = None

    async def configure(self):
        ep = self.ep
        await self.driver.configure(kp=ep.kp, kv=ep.kv, damping=ep.damping, law=ep.law,
                                    kn=ep.kn, rate_limit=ep.rate_limit, gate=ep.gate,
                                    threshold=ep.threshold, trajectory=True)

    async def load(self, i):
        self.segment = self.packed[i]
        await self.driver.load_segment(self.segment)

    async def step(self, q, dq, k) -> StepOut:
        from golden.fixed.taskspace.trajectory import evaluate_fixed
        res = await self.driver.step(q, dq, tick=k)
        sp = evaluate_fixed(self.segment, [k]).si()   # the targets the unit computed
        return StepOut(res.tau, res.flags, res.cycles, res.updated, sp.p[0], sp.R[0])


class Record:
    """An episode's per-step values as they come (q, dq and each StepOut), turned into the
    OUT.npz arrays (module docstring) by `arrays`."""
    FIELDS = ("q", "dq", "tau", "flags", "cycles", "updated", "p_d", "R_d")

    def __init__(self):
        self.lists = {k: [] for k in self.FIELDS}

    def add(self, q, dq, out: StepOut):
        for name, v in zip(self.FIELDS, (q, dq, out.tau, out.flags, out.cycles, out.updated,
                                         out.p_d, out.R_d)):
            self.lists[name].append(v)

    def arrays(self, robot, period) -> dict:
        """{field: array} plus t and the plant's end-effector pose (with_poses)."""
        res = {k: np.array(v) for k, v in self.lists.items()}
        res["updated"] = res["updated"].astype(bool).reshape(len(res["q"]), len(GROUP_NAMES))
        res["t"] = np.arange(len(res["q"])) * period
        return with_poses(robot, res)


async def run_episode(ep: Episode, robot, controller, progress=False) -> dict:
    """Run the episode on a fresh plant -> the OUT.npz arrays (module docstring)."""
    from sim.plant import Plant
    plant = Plant(robot, ep.plant, ep.period)
    plant.reset(robot.q_home if ep.q0 is None else ep.q0)
    starts = np.array([s.t0 for s in ep.segment_list()])
    K, active = ep.ticks(), None
    rec = Record()
    steps = range(K)
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, desc=f"{ep.controller} {robot.name}", unit="step", file=sys.stderr)
    for k in steps:
        i = active_segment(starts, k * ep.period)
        if i != active:
            await controller.load(i)
            active = i
        q, dq = plant.q, plant.dq
        out = await controller.step(q, dq, k)
        plant.step(out.tau)
        rec.add(q, dq, out)
    return rec.arrays(robot, ep.period)


def with_poses(robot, res) -> dict:
    """Add the plant's end-effector pose p (K, 3), R (K, 3, 3) (float forward kinematics)."""
    from golden.tsctc import pose
    p, R = pose(robot, res["q"])
    return {**res, "p": p, "R": R}


def metrics(res) -> dict:
    """Tracking (position mm, orientation mrad: RMSE and max), skips per group, flag counts."""
    from golden.tsctc import orientation_error
    ep_ = np.linalg.norm(res["p"] - res["p_d"], axis=1) * 1e3
    eo = np.linalg.norm(orientation_error(res["R"], res["R_d"]), axis=1) * 1e3
    flags = np.asarray(res["flags"], dtype=np.int64)
    return {"steps": len(ep_), "pos_rmse_mm": float(np.sqrt(np.mean(ep_ ** 2))),
            "pos_max_mm": float(ep_.max()), "ori_rmse_mrad": float(np.sqrt(np.mean(eo ** 2))),
            "ori_max_mrad": float(eo.max()),
            "skipped": {g: float(1 - res["updated"][:, k].mean())
                        for k, g in enumerate(GROUP_NAMES)},
            "flags": {nm: int(np.count_nonzero(flags & bit)) for bit, nm in FLAG_NAMES.items()
                      if np.any(flags & bit)}}


def flag_text(flags: dict) -> str:
    """metrics()'s flag counts as "name xN, ..." (or "none")."""
    return ", ".join(f"{k} x{v}" for k, v in flags.items()) or "none"


def report(ep: Episode, m: dict) -> str:
    skipped = ", ".join(f"{g} {100 * v:.1f} %" for g, v in m["skipped"].items())
    flags = flag_text(m["flags"])
    return (f"{ep.controller} on {ep.robot} ({ep.plant} plant, law {ep.law}, gate "
            f"{'on' if ep.gate else 'off'}), {m['steps']} steps at {ep.rate:g} Hz\n"
            f"  position error: RMSE {m['pos_rmse_mm']:.4f} mm, max {m['pos_max_mm']:.4f} mm\n"
            f"  orientation error: RMSE {m['ori_rmse_mrad']:.4f} mrad, "
            f"max {m['ori_max_mrad']:.4f} mrad\n"
            f"  updates skipped: {skipped}\n  flags raised (steps): {flags}")


def run(ep: Episode, progress=False) -> dict:
    """Run `ep` with its controller -> the OUT arrays."""
    import asyncio
    from golden.robot import load_robot
    robot = load_robot(ep.robot, ep.ee_frame)
    if ep.controller == "rtl":
        return run_rtl(ep)
    make = {"golden": GoldenController, "fixed": FixedController}[ep.controller]
    return asyncio.run(run_episode(ep, robot, make(robot, ep), progress))


def run_rtl(ep: Episode) -> dict:
    """The episode on the Verilog top in cocotb (sim/tb_closed_loop.py) -> the OUT arrays."""
    from hw.build import verilog
    from sim.runner import run_testbench
    vec = {k: np.array(v if v is not None else np.nan) for k, v in asdict(ep).items()}
    res = run_testbench(ep.sim, verilog(ep.robot, ep.ee_frame, TOP), TOP, "sim.tb_closed_loop",
                        vec, {"CORKI_SEED": str(ep.seed), "CORKI_PAUSE": str(ep.pause)}, None,
                        "closed_loop")
    if res.get("fails") or "rtl" not in res:
        raise RuntimeError(f"the closed-loop testbench failed: see "
                           f"{Path(res['results']).parent / 'sim.log'}")
    from golden.robot import load_robot
    return with_poses(load_robot(ep.robot, ep.ee_frame), res["rtl"])


def episode_from_vectors(vec) -> Episode:
    """The Episode run_rtl sent to the testbench (NaN stands for None)."""
    kw = {}
    for k, v in vec.items():
        v = v.item() if np.ndim(v) == 0 else v
        if isinstance(v, float) and np.isnan(v):
            v = None
        kw[k] = str(v) if isinstance(v, np.str_) else v
    return Episode(**kw)


def _floats(text, what, n=None):
    try:
        v = np.array([float(x) for x in str(text).split(",")])
    except ValueError:
        raise ValueError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not np.all(np.isfinite(v)) or (n is not None and v.shape != (n,)):
        raise ValueError(f"{what} must be {n or 'some'} finite numbers, got {text!r}")
    return v


def start_angles(text, robot) -> np.ndarray:
    """--q0 (n comma-separated angles, rad) -> (n,), within the joint limits (ValueError)."""
    q0 = _floats(text, "--q0", robot.n)
    if np.any((q0 < robot.q_min) | (q0 > robot.q_max)):
        raise ValueError(f"--q0 is outside the joint limits {robot.q_min} .. {robot.q_max}")
    return q0


def check_nonnegative(args, names):
    """ValueError unless each option given (not None) is finite and >= 0 (rate: > 0)."""
    for name in names:
        v = getattr(args, name)
        if v is not None and (not np.isfinite(v) or v < 0 or (name == "rate" and v == 0)):
            raise ValueError(f"--{name.replace('_', '-')} must be finite and "
                             f"{'> 0' if name == 'rate' else '>= 0'}, got {v}")


def load_episode(args) -> Episode:
    """The command line -> a checked Episode (ValueError with one clear line otherwise)."""
    from golden.fixed.taskspace.control_step import build_program
    from golden.robot import load_robot
    from golden.trajectory import load_segments
    robot = load_robot(args.robot, args.ee_frame)
    build_program(robot)                   # sizes the words; refuses an arm none can hold
    try:
        segs = load_segments(args.segments)
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"cannot read segments from {args.segments}: {exc}") from None
    if not segs:
        raise ValueError(f"{args.segments} holds no segment")
    q0 = None if args.q0 is None else start_angles(args.q0, robot)
    check_nonnegative(args, ("kp", "kv", "kn", "damping", "rate", "hold", "threshold"))
    if args.threshold is not None and args.gate != "on":
        raise ValueError("--threshold needs --gate on")
    if not 0.0 <= args.pause < 1.0:           # (NaN fails too) 1: the bus would never move
        raise ValueError(f"--pause is a probability in [0, 1), got {args.pause}")
    ep = Episode(robot=args.robot, ee_frame=args.ee_frame,
                 segments=np.array([s.to_array() for s in segs]), controller=args.controller,
                 q0=q0, plant=args.plant, gate=args.gate == "on",
                 threshold=args.threshold or 0.0, law=args.law, kp=args.kp, kv=args.kv,
                 kn=args.kn, damping=args.damping, rate_limit=args.rate_limit, rate=args.rate,
                 hold=args.hold, sim=args.sim, seed=args.seed, pause=args.pause)
    _check_words(robot, ep)
    if ep.ticks() >= 1 << 31:                 # the state frame's tick is a 32-bit word
        raise ValueError(f"the episode is {ep.ticks()} control steps (--hold {args.hold} s at "
                         f"{args.rate:g} Hz); the 32-bit tick holds {(1 << 31) - 1}")
    return ep


def _check_words(robot, ep: Episode):
    """What the host would refuse before the first frame: options outside their words,
    segments pack_segment cannot hold (both ValueError)."""
    from golden.fixed.taskspace import control_step as ts
    from golden.fixed.taskspace.trajectory import pack_segment
    ts.gains_fixed(ep.kp, ep.kv, 1)
    ts.damping_fixed(ep.damping, 1)
    ts.options_fixed(ep.law, ep.kn, False, ep.rate_limit, ep.gate, ep.threshold)
    for k, s in enumerate(ep.segment_list()):
        try:
            pack_segment(s, ep.period)
        except ValueError as exc:
            raise ValueError(f"segment {k}: {exc}") from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.closed_loop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", required=True)
    ap.add_argument("--ee-frame")
    ap.add_argument("--segments", required=True, help="docs/TRAJECTORY.md .npz")
    ap.add_argument("--q0", help="n comma-separated joint angles, rad (default: q_home)")
    ap.add_argument("--controller", required=True, choices=CONTROLLERS)
    ap.add_argument("--sim", default="verilator", choices=["verilator", "icarus"])
    ap.add_argument("--plant", default="exact", choices=["exact", "mismatch"])
    ap.add_argument("--gate", default="off", choices=["on", "off"])
    ap.add_argument("--threshold", type=float)
    ap.add_argument("--law", default="paper", choices=["paper", "joint-bias"])
    ap.add_argument("--kp", type=float, default=400.0)
    ap.add_argument("--kv", type=float, default=40.0)
    ap.add_argument("--kn", type=float, default=0.0, help="null-space damping, N m s/rad")
    ap.add_argument("--damping", type=float, default=0.01)
    ap.add_argument("--rate-limit", type=float, help="N m per step (default: off)")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz")
    ap.add_argument("--hold", type=float, default=0.0, help="s after the last segment")
    ap.add_argument("--seed", type=int, default=1, help="rtl: seed of the bus pauses")
    ap.add_argument("--pause", type=float, default=0.0,
                    help="rtl: probability that a bus channel pauses in a cycle")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    try:
        ep = load_episode(args)
        if ep.controller == "rtl":
            from sim.runner import available_simulators
            if ep.sim not in available_simulators():
                raise ValueError(f"simulator {ep.sim} not available "
                                 f"(found {available_simulators()})")
        res = run(ep, progress=True)
    except ValueError as exc:
        print(f"sim.closed_loop: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"sim.closed_loop: {exc}", file=sys.stderr)
        return 1
    np.savez(args.out, **res)
    print(report(ep, metrics(res)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
