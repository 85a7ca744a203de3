"""The host driver: one class that configures the accelerator, sends states or trajectory
segments and reads torques and counters, over any backend with four coroutines.

    drv = Corki(robot, backend)
    await drv.configure(kp=400, kv=40, damping=0.01, gate=True, threshold=0.005)
    res = await drv.step(q, dq, p_d, R_d, dx_d, ddx_d)      # -> StepResult (tau in N m, ...)
    await drv.load_segment(segment); await drv.configure(trajectory=True)
    res = await drv.step(q, dq, tick=k)
    print(await drv.counters())

Backends (the same calling code runs on both):
    sim.axi_backend.CocotbBackend   cocotbext-axi masters on the Verilog top (simulation)
    DevMemBackend (below)           the ZC706's Linux: registers through /dev/mem (or a UIO
                                    map), frames through the AXI DMA of the board flow
                                    (hw/host/vivado.py) in simple mode; not run on a board here
A backend provides `read(offset)`, `write(offset, value)` -> AXI response, `send(words)` (one
state frame) and `recv()` -> words (one result frame), all awaitable.

Every float goes through the model's own conversions (golden.fixed: the words the RTL sees
are the ones the model is checked with), and the driver refuses, with one clear ValueError
before anything reaches the bus: non-finite values, wrong shapes, gains, damping, Kn, a rate
limit or a threshold outside their words, a segment pack_segment refuses. q and dq beyond the
joint limits are not refused: the hardware clamps and flags them (FLAG_* in the result).
"""
from __future__ import annotations

import mmap
import os
import time
from dataclasses import dataclass

import numpy as np

from golden.fixed.dataflow.top import quantize_states
from golden.fixed.datapath.formats import TORQUE
from golden.fixed.taskspace import control_step as ts
from golden.fixed.taskspace.gate import GROUP_NAMES
from golden.fixed.taskspace.trajectory import SEGMENT_WORDS, pack_segment
from hw.host.frames import SEQ_BITS, open_result, state_frame
from hw.host.registers import register_map

MASK = (1 << 32) - 1


@dataclass
class StepResult:
    """One result frame, decoded: tau (n,) N m (after the clamp and the rate limit), the
    words themselves, flags (FLAG_* bits), cycles, updated (bool per matrix group), expired,
    early, seq."""
    tau: np.ndarray
    tau_words: np.ndarray
    flags: int
    cycles: int
    updated: tuple
    expired: bool
    early: bool
    seq: int


def _signed(w):
    return w - (1 << 32) if w >> 31 else w


def _real(x, name):
    """x as a float array; ValueError unless it holds real numbers (a complex value would
    lose its imaginary part silently, a string or an object would fail deep inside)."""
    a = np.asarray(x)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return a.astype(float)


class Corki:
    """Driver of one accelerator for `robot` over `backend` (module docstring)."""

    def __init__(self, robot, backend):
        self.robot, self.n, self.backend = robot, robot.n, backend
        self.regmap = register_map(robot)
        self.reg = {r.name: r for r in self.regmap}
        self.trajectory = False
        self.seq = 0

    # ---- registers ----------------------------------------------------------------------
    async def _write(self, name, value, k=0):
        resp = await self.backend.write(self.reg[name].offset + 4 * k, int(value) & MASK)
        if resp != 0:
            raise RuntimeError(f"write of {name}[{k}] answered {resp}")

    async def _read(self, name, k=0):
        return await self.backend.read(self.reg[name].offset + 4 * k)

    async def configure(self, kp=400.0, kv=40.0, damping=ts.DEFAULT_DAMPING, law="paper",
                        kn=0.0, gravity_free=False, rate_limit=None, gate=False,
                        threshold=0.0, trajectory=False, run=True, watchdog=None):
        """Gains (scalar or per task axis), damping, the law, Kn, the gravity-free output, a
        torque-rate limit (N m per step or None), the gate and its threshold, the targets'
        source (trajectory=True: the loaded segment at each step's tick). Refuses values
        outside their words (ValueError) before writing anything."""
        kpw, kvw = ts.gains_fixed(kp, kv, 1)
        dw = int(ts.damping_fixed(damping, 1)[0])
        opts = ts.options_fixed(law, kn, gravity_free, rate_limit, gate, threshold)
        for k in range(ts.TASK_AXES):
            await self._write("KP", kpw[0][k], k)
            await self._write("KV", kvw[0][k], k)
        await self._write("DAMPING", dw)
        await self._write("KN", opts.kn)
        await self._write("RATE_LIMIT", opts.rate)
        await self._write("THRESHOLD", opts.threshold)
        if watchdog is not None:
            await self._write("WATCHDOG", int(watchdog))
        ctl = self.reg["CONTROL"]
        value = ((int(run) << ctl.field("RUN").bit) | (int(gate) << ctl.field("GATE").bit)
                 | (int(trajectory) << ctl.field("TRAJECTORY").bit)
                 | (int(gravity_free) << ctl.field("GRAVITY_FREE").bit)
                 | (ts.LAWS.index(law) << ctl.field("LAW").bit))
        await self._write("CONTROL", value)
        self.trajectory = bool(trajectory)

    async def load_segment(self, segment):
        """A golden.trajectory.Segment (or its packed words) -> the SEGMENT registers (the
        last word commits it to the trajectory unit)."""
        words = segment if isinstance(segment, dict) else pack_segment(segment)
        missing = [w for w in SEGMENT_WORDS if w not in words]
        unknown = sorted(set(words) - set(SEGMENT_WORDS))
        if missing or unknown:
            raise ValueError(f"a packed segment has the {len(SEGMENT_WORDS)} SEGMENT_WORDS: "
                             f"{len(missing)} missing {missing[:3]}, {len(unknown)} unknown "
                             f"{unknown[:3]}")
        for name in SEGMENT_WORDS:
            v = words[name]
            if int(v) != v or not -(1 << 31) <= int(v) < 1 << 32:
                raise ValueError(f"segment word {name} = {v!r} is not a 32-bit integer")
        for k, name in enumerate(SEGMENT_WORDS):
            await self._write("SEGMENT", words[name], k)

    async def counters(self) -> dict:
        """STEPS (read low word first: atomic), CYCLES_LAST / MAX, UPDATES / SKIPS per group,
        DROPPED_FRAMES, CHECKSUM_ERRORS, BUS_ERRORS, WATCHDOG_TRIPS, LOST_STEPS."""
        lo = await self._read("STEPS")
        hi = await self._read("STEPS", 1)
        out = {"steps": hi << 32 | lo}
        for name in ("CYCLES_LAST", "CYCLES_MAX", "DROPPED_FRAMES", "CHECKSUM_ERRORS",
                     "BUS_ERRORS", "WATCHDOG_TRIPS", "LOST_STEPS"):
            out[name.lower()] = await self._read(name)
        for name in ("UPDATES", "SKIPS"):
            out[name.lower()] = {g: await self._read(name, k) for k, g in enumerate(GROUP_NAMES)}
        return out

    async def status(self, clear=False) -> int:
        """STATUS (sticky flags, FRAME_ERROR, BUS_ERROR, BUSY); clear=True clears the sticky
        bits it read."""
        value = await self._read("STATUS")
        if clear:
            await self._write("STATUS", value)
        return value

    # ---- frames -------------------------------------------------------------------------
    def state_frame(self, q, dq, p_d=None, R_d=None, dx_d=None, ddx_d=None, tick=None) -> list:
        """One state's words (header first), refusing what the hardware must never see."""
        q = _real(q, "q").reshape(-1)
        dq = _real(dq, "dq").reshape(-1)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise ValueError(f"q and dq must have {self.n} entries each")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise ValueError("q and dq must be finite")
        qf, dqf, sat = quantize_states(q[None], dq[None])
        if sat[0]:
            raise ValueError("q or dq is outside its word's range (ANGLE, JOINT_VEL)")
        words = {"q": qf[0], "dq": dqf[0]}
        if self.trajectory:
            if (tick is None or not np.isfinite(tick) or int(tick) != tick
                    or not -(1 << 31) <= int(tick) < 1 << 31):
                raise ValueError("trajectory mode: a step needs an integer tick (32-bit)")
            words["tick"] = [int(tick)]
        else:
            targets = [p_d, R_d, dx_d, ddx_d]
            if any(x is None for x in targets):
                raise ValueError("host-target mode: a step needs p_d, R_d, dx_d and ddx_d")
            for name, x, shape in zip(("p_d", "R_d", "dx_d", "ddx_d"), targets,
                                      ((3,), (3, 3), (6,), (6,))):
                if np.shape(x) != shape:
                    raise ValueError(f"{name} must have shape {shape}, got {np.shape(x)}")
            targets = [_real(x, name) for name, x in zip(("p_d", "R_d", "dx_d", "ddx_d"),
                                                         targets)]
            if not all(np.all(np.isfinite(x)) for x in targets):
                raise ValueError("targets must be finite")
            pd, Rd, dxd, ddxd, sat = ts.targets_fixed(*targets, 1)
            if sat[0]:
                raise ValueError("a target is outside its word's range")
            words.update(p_d=pd[0], R_d=Rd[0].reshape(-1), dx_d=dxd[0], ddx_d=ddxd[0])
        seq = self.seq
        self.seq = (self.seq + 1) % (1 << SEQ_BITS)
        return state_frame(seq, {f: np.asarray(v).reshape(-1) for f, v in words.items()},
                           self.n, self.trajectory)

    def decode(self, words) -> StepResult:
        """A result frame's words -> StepResult (a malformed one, or one whose checksum is
        wrong, raises RuntimeError)."""
        try:
            words = open_result(words, self.n)
        except ValueError as e:
            raise RuntimeError(f"malformed result frame ({e}): {[hex(w) for w in words]}") \
                from None
        n, G = self.n, len(GROUP_NAMES)
        tau = np.array([_signed(w) for w in words[1:1 + n]], dtype=np.int64)
        flags, cycles, groups = words[1 + n:]
        return StepResult(tau=tau * TORQUE.lsb, tau_words=tau, flags=flags, cycles=cycles,
                          updated=tuple(bool(groups >> g & 1) for g in range(G)),
                          expired=bool(groups >> G & 1), early=bool(groups >> (G + 1) & 1),
                          seq=words[0] & ((1 << SEQ_BITS) - 1))

    async def send(self, q, dq, p_d=None, R_d=None, dx_d=None, ddx_d=None, tick=None) -> int:
        """Send one state frame (results come back in order: `receive`) -> its seq."""
        frame = self.state_frame(q, dq, p_d, R_d, dx_d, ddx_d, tick)
        await self.backend.send(frame)
        return frame[0] & ((1 << SEQ_BITS) - 1)

    async def receive(self) -> StepResult:
        return self.decode(await self.backend.recv())

    async def step(self, q, dq, p_d=None, R_d=None, dx_d=None, ddx_d=None, tick=None):
        """One control step: send the state, wait for its torques."""
        seq = await self.send(q, dq, p_d, R_d, dx_d, ddx_d, tick)
        res = await self.receive()
        if res.seq != seq:
            raise RuntimeError(f"result for frame {res.seq}, expected {seq}")
        return res


class DevMemBackend:
    """The ZC706 under Linux: the accelerator's registers and the AXI DMA's (simple mode,
    PG021 register offsets) mapped from /dev/mem (or a UIO device), frames through a
    physically contiguous buffer (e.g. a u-dma-buf or reserved-memory region at buf_phys).
    Addresses are those hw/host/vivado.py assigns. Not exercised on a board in this project:
    the simulation backend is what the tests run."""
    DMACR, DMASR, SA, LENGTH = 0x00, 0x04, 0x18, 0x28          # MM2S (to the accelerator)
    S2MM = 0x30                                                # S2MM registers: MM2S's + 0x30
    DA = 0x48
    RUNSTOP, IDLE, IOC = 1, 1 << 1, 1 << 12

    def __init__(self, regs_phys=0x43C00000, dma_phys=0x40400000, buf_phys=None,
                 buf_size=1 << 16, device="/dev/mem", timeout=1.0):
        if buf_phys is None:
            raise ValueError("DevMemBackend needs buf_phys: a physically contiguous buffer")
        self.fd = os.open(device, os.O_RDWR | os.O_SYNC)
        self.regs = mmap.mmap(self.fd, 0x1000, offset=regs_phys)
        self.dma = mmap.mmap(self.fd, 0x1000, offset=dma_phys)
        self.buf = mmap.mmap(self.fd, buf_size, offset=buf_phys)
        self.buf_phys, self.half, self.timeout = buf_phys, buf_size // 2, timeout
        for base in (0, self.S2MM):
            self._dma_w(base + self.DMACR, self.RUNSTOP)

    def _dma_w(self, off, v):
        self.dma[off:off + 4] = int(v).to_bytes(4, "little")

    def _dma_r(self, off):
        return int.from_bytes(self.dma[off:off + 4], "little")

    async def read(self, offset):
        return int.from_bytes(self.regs[offset:offset + 4], "little")

    async def write(self, offset, value):
        self.regs[offset:offset + 4] = int(value).to_bytes(4, "little")
        return 0                        # /dev/mem gives no AXI response: a bus error faults

    async def send(self, words):
        data = b"".join(int(w).to_bytes(4, "little") for w in words)
        self.buf[0:len(data)] = data
        self._dma_w(self.DMASR, self.IOC)
        self._dma_w(self.SA, self.buf_phys)
        self._dma_w(self.LENGTH, len(data))         # starts the transfer
        self._wait(0)

    async def recv(self):
        self._dma_w(self.S2MM + 0x04, self.IOC)
        self._dma_w(self.DA, self.buf_phys + self.half)
        self._dma_w(self.S2MM + self.LENGTH, self.half)
        self._wait(self.S2MM)
        got = self._dma_r(self.S2MM + self.LENGTH)  # bytes actually written (to TLAST)
        data = self.buf[self.half:self.half + got]
        return [int.from_bytes(data[k:k + 4], "little") for k in range(0, got, 4)]

    def _wait(self, base):
        end = time.monotonic() + self.timeout
        while not self._dma_r(base + self.DMASR) & (self.IOC | self.IDLE):
            if time.monotonic() > end:
                raise TimeoutError("AXI DMA transfer did not complete")
