"""cocotb soak testbench of the whole accelerator through its bus ports (Verilog top corki_axi,
cocotbext-axi on every port), checked step by step against the bit-accurate model.

Driven by environment variables (set by sim/soak.py):
    CORKI_SEED          seed of everything random here (printed)
    CORKI_SOAK_STEPS    result frames to check (the run stops once that many were checked)
    CORKI_SOAK_FAULTS   1: inject faults (bit flips / stuck-at bits in q, dq, target and header
                        words, frames too short / too long / cut without TLAST, hangs, resets
                        in every phase of a step)
    CORKI_SOAK_FAULT_RATE  probability that a batch carries a corrupted frame (0.35)
    CORKI_SOAK_PHASES   "poses,h": cycles after a step's acceptance at which its link poses are
                        done and the dataflow result (h) is valid (sim.timeline, measured)
    CORKI_SOAK_OUT      JSON summary written at the end; CORKI_SOAK_PROGRESS: a file the
                        progress count is written to (sim/soak.py shows it with tqdm)

The test runs events until enough steps were checked: batches of 1-8 state frames sent back to
back (at most one of them faulty with --faults), in host-target mode or (about one batch in five)
in trajectory mode (a new segment through the SEGMENT registers, frames of q, dq and a tick,
the segment sometimes ending or starting within the batch; faults then hit the tick word where
host mode's hit a target, reported as traj_<fault>), register writes between batches (gains,
damping, threshold, gate, rate limit, Kn, law, gravity-free: the model follows them; with
faults some KP / KV / KN / DAMPING words raw, any 32 bits: the slave saturates them and sets
STATUS.CONFIG_SAT), SOFT_RESET and aresetn pulses between batches, and with faults hangs (the
watchdog must trip), resets timed into a step, and SOFT_RESETs timed into a burst of 2-4
frames (several steps in flight, queued or half read). Every result frame is compared (==) with the model's (the cycles word
aside); the seqs give lost / duplicated / reordered; the counters (STEPS, DROPPED_FRAMES,
CHECKSUM_ERRORS, LOST_STEPS, WATCHDOG_TRIPS, UPDATES / SKIPS, CYCLES_LAST) and STATUS are read
after every batch and compared with the testbench's own counts.
"""
import copy
import dataclasses
import json
import os
import random
import time

import numpy as np
import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, RisingEdge
from cocotbext.axi import (AxiLiteBus, AxiLiteMaster, AxiStreamBus, AxiStreamFrame,
                           AxiStreamSink, AxiStreamSource)

from sim.tb_axi import OKAY, read, to_bytes, to_words, write
from sim.tb_common import seed_from_env

MASK = (1 << 32) - 1


def varying_pauses(rng, burst_max=48):
    """A pause generator whose probability changes every few hundred cycles (0 .. 0.6), with
    rare bursts of up to `burst_max` paused cycles."""
    while True:
        p = rng.choice((0.0, 0.05, 0.2, 0.4, 0.6))
        for _ in range(rng.randint(100, 1500)):
            if rng.random() < 0.002:
                for _ in range(rng.randint(1, burst_max)):
                    yield True
            yield rng.random() < p


class Soak:
    """The soak's state: the DUT's bus masters, the seeded random sources, the model's carried
    state and the counts (sent, checked, lost, faults by kind) the summary line reports; its
    methods run batches, inject faults and compare every result frame with the model."""

    def __init__(self, dut, seed, faults, phases):
        from golden.fixed.taskspace import control_step as ts
        from golden.fixed.taskspace import gate as gate_model
        from golden.robot import load_robot
        from hw.host.frames import open_result, result_frame_length, state_words
        from hw.host.registers import register_map
        self.dut, self.seed, self.faults = dut, seed, faults
        self.fault_rate = float(os.environ.get("CORKI_SOAK_FAULT_RATE", "0.35"))
        self.hit = ""
        self.rng = random.Random(seed)
        self.nrng = np.random.default_rng(seed)
        self.ts, self.gate_model = ts, gate_model
        self.robot = load_robot("panda")
        self.n = self.robot.n
        self.regmap = register_map(self.robot)
        self.reg = {r.name: r for r in self.regmap}
        self.state_words = state_words
        self.trajectory = False                   # the batch being sent is trajectory mode
        self.segment = None                       # its packed segment (loaded for the batch)
        self.tick = self.rng.randrange(1 << 20)   # the host's control tick (trajectory mode)
        self.W = result_frame_length(self.n)      # a received frame, checksum included
        self.open_result = open_result
        self.cw = 1 + self.n + 1                  # the cycles word
        self.poses, self.h = phases
        st = self.reg["STATUS"]
        self.fe_bit = 1 << st.field("FRAME_ERROR").bit
        self.wd_bit = 1 << st.field("WATCHDOG").bit
        self.busy_bit = 1 << st.field("BUSY").bit
        self.sat_bit = 1 << st.field("CONFIG_SAT").bit
        self.seq = 0
        self.cycle = 0
        self.frame_restart = False         # the frame input restarted (a trip): next beat a header
        self.q = None
        self.stats = dict(steps=0, frames_sent=0, lost=0, duplicated=0, reordered=0,
                          mismatches=0, counter_errors=0, soft_resets=0, aresets=0,
                          config_writes=0, batches=0, trajectory_batches=0,
                          trajectory_steps=0, expired_steps=0, early_steps=0)
        self.injected, self.detected = {}, {}
        self.phase_hits = {}
        self.errors = []
        self.reset_config()

    # ---- the mirror of the registers and the model state -------------------------------
    def reset_config(self):
        """The registers' reset values (after aresetn) and a fresh model state."""
        r = self.reg
        self.kp = [int(x) for x in r["KP"].resets]
        self.kv = [int(x) for x in r["KV"].resets]
        self.damping = int(r["DAMPING"].resets[0])
        self.opts = self.ts.Options()
        self.watchdog = int(r["WATCHDOG"].resets[0])
        self.reset_counts()
        self.new_epoch()

    def reset_counts(self):
        self.c = dict(steps=0, dropped=0, checksum=0, lost=0, trips=0)
        self.sticky = 0
        self.last_cycles = 0

    def new_epoch(self):
        """SOFT_RESET, a trip or aresetn: the datapath starts from reset."""
        self.carry = self.ts.Carry(self.n)
        self.upd = [0] * 3
        self.skp = [0] * 3

    @property
    def swords(self):
        """(field, index) of each state-frame word after the header, in the batch's mode."""
        return self.state_words(self.n, self.trajectory)

    def signed(self, x):
        x &= MASK
        return x - (1 << 32) if x >> 31 else x

    def control_word(self, soft=False, trajectory=False):
        ctl = self.reg["CONTROL"]
        return ((1 << ctl.field("RUN").bit) | (int(self.opts.gate) << ctl.field("GATE").bit)
                | (int(trajectory) << ctl.field("TRAJECTORY").bit)
                | (int(self.opts.gravity_free) << ctl.field("GRAVITY_FREE").bit)
                | (self.ts.LAWS.index(self.opts.law) << ctl.field("LAW").bit)
                | (int(soft) << ctl.field("SOFT_RESET").bit))

    # ---- stimuli -------------------------------------------------------------------------
    def states(self, B):
        """B consecutive states: a random walk (the gate sees small moves), sometimes a jump,
        sometimes a joint beyond its limits (clamp flags)."""
        from golden.numerics import make_targets
        from golden.tsctc import terms
        robot = self.robot
        qs, dqs = [], []
        for _ in range(B):
            if self.q is None or self.rng.random() < 0.05:
                q, dq = robot.random_states(1, self.nrng)
                self.q, self.dq = q[0], dq[0]
            else:
                step = self.nrng.normal(0, self.rng.choice((1e-4, 1e-3, 1e-2)), self.n)
                self.q = np.clip(self.q + step, robot.q_min, robot.q_max)
                self.dq = np.clip(self.dq + self.nrng.normal(0, 0.02, self.n),
                                  -robot.dq_max, robot.dq_max)
            q, dq = self.q.copy(), self.dq.copy()
            if self.rng.random() < 0.02:
                i = self.rng.randrange(self.n)
                q[i] = (robot.q_max[i] if self.rng.random() < 0.5 else robot.q_min[i]) + \
                    self.rng.choice((-1, 1)) * 0.05
            if self.rng.random() < 0.02:
                dq[self.rng.randrange(self.n)] = self.rng.choice((-1, 1)) * 1.2 * \
                    robot.dq_max[0]
            qs.append(q)
            dqs.append(dq)
        q, dq = np.array(qs), np.array(dqs)
        t = terms(robot, q, dq)
        p_d, R_d, dx_d, ddx_d = make_targets(robot, t, self.nrng)
        from sim.step import step_words
        w = step_words(robot, q, dq, p_d, R_d, dx_d, ddx_d, 400.0, 40.0, 0.01)[0]
        if self.trajectory:                            # one tick a step, as a controller's
            w["tick"] = np.arange(self.tick, self.tick + B, dtype=np.int64).reshape(B, 1)
            self.tick += B
        return w

    def frame_of(self, w, b, seq):
        """Step b of the words w as a state frame, sealed with its checksum."""
        from hw.host.frames import state_frame
        return state_frame(seq, {f: np.asarray(w[f][b]).reshape(-1) for f, _ in self.swords},
                           self.n, self.trajectory)

    def words_of(self, frames):
        """State frames (as the accelerator reads them) -> the model's words dict."""
        B = len(frames)
        fields = {}
        for j, (f, i) in enumerate(self.swords):
            fields.setdefault(f, []).append([self.signed(fr[1 + j]) for fr in frames])
        out = {f: np.array(v, dtype=np.int64).T for f, v in fields.items()}
        if self.trajectory:                 # the targets: the segment's at each frame's tick
            out.update(targets_from=1, segment=self.segment)
        else:
            out["tick"] = np.zeros((B, 1), dtype=np.int64)
        out.update(kp=np.array(self.kp, np.int64), kv=np.array(self.kv, np.int64),
                   damping=self.damping, opts=self.opts)
        return out

    def model(self, frames, carry):
        """The model's result frames (cycles word 0) for state frames run in order from
        `carry` (updated in place)."""
        from hw.host.frames import groups_word, result_body
        from sim.step import model_step
        if not frames:
            return [], None
        _, out = model_step(self.robot, self.words_of(frames), carry)
        res = []
        for b, fr in enumerate(frames):
            res.append(result_body(fr[0], out.tau[b], out.flags[b], 0,
                                   groups_word(out.updated[b], out.expired[b], out.early[b])))
        return res, out

    # ---- faults --------------------------------------------------------------------------
    FRAME_FAULTS = ("flip_q", "flip_dq", "flip_target", "stuck_q", "stuck_dq", "stuck_target",
                    "flip_seq", "flip_checksum", "flip_magic", "short", "long", "cut_no_tlast")

    def field_range(self, which):
        idx = [1 + j for j, (f, _) in enumerate(self.swords)
               if (f == which) or (which == "target" and f not in ("q", "dq"))]
        return idx

    def corrupt(self, frame, kind):
        """-> (list of beats lists to send, the frame the accelerator reads or None (dropped)).
        A frame of the right length and magic is read when its checksum word is the CRC of
        its other words (hw.host.frames.checksum: what FrameIn computes), else dropped."""
        from hw.host.frames import checksum
        sends, fr = self._corrupted(frame, kind)
        if fr is not None and checksum(fr[:-1]) != fr[-1]:
            fr = None
            self.c["checksum"] += 1            # CHECKSUM_ERRORS counts it (and DROPPED_FRAMES)
        return sends, fr

    def _corrupted(self, frame, kind):
        fr = list(frame)
        self.hit = ""
        if kind == "flip_checksum":
            fr[-1] ^= 1 << self.rng.randrange(32)
            return [fr], fr
        if kind.startswith(("flip_", "stuck_")) and kind not in ("flip_seq", "flip_magic"):
            word = self.rng.choice(self.field_range(kind.split("_")[1]))
            bit = self.rng.randrange(32)
            self.hit = f"{self.swords[word - 1][0]}:"        # the field, for the report
            if kind.startswith("flip"):
                fr[word] ^= 1 << bit
            elif self.rng.random() < 0.5:
                fr[word] |= 1 << bit
            else:
                fr[word] &= ~(1 << bit) & MASK
            return [fr], fr
        if kind == "flip_seq":
            fr[0] ^= 1 << self.rng.randrange(16)
            return [fr], fr
        if kind == "flip_magic":
            fr[0] ^= 1 << (16 + self.rng.randrange(16))
            return [fr], None
        if kind == "short":
            return [fr[:self.rng.randrange(1, len(fr))]], None
        if kind == "long":
            return [fr + [self.rng.getrandbits(32) for _ in range(self.rng.randint(1, 4))]], None
        raise ValueError(kind)

    # ---- bus helpers ---------------------------------------------------------------------
    async def rd(self, name, k=0):
        v, resp = await read(self.master, self.reg[name].offset + 4 * k)
        if resp != OKAY:
            self.error(f"read {name}[{k}] answered {resp}")
        return v

    async def wr(self, name, value, k=0):
        resp = await write(self.master, self.reg[name].offset + 4 * k, int(value) & MASK)
        if resp != OKAY:
            self.error(f"write {name}[{k}] answered {resp}")

    def error(self, text):
        self.stats["counter_errors"] += 1
        if len(self.errors) < 50:
            self.errors.append(f"step {self.stats['steps']}: {text}")
        self.dut._log.error(text)

    # ---- the clock-side monitor ----------------------------------------------------------
    async def monitor(self):
        d = self.dut
        in_frame = False
        self.ev = dict(h0=[], hl=[], o0=[], ol=[], b=[], beats=[])
        out_frame = False
        bprev = 0
        while True:
            await RisingEdge(d.aclk)
            self.cycle += 1
            if int(d.s_axis_tvalid.value) and int(d.s_axis_tready.value):
                self.ev["beats"].append(self.cycle)
                if not in_frame:
                    self.ev["h0"].append(self.cycle)
                in_frame = not int(d.s_axis_tlast.value)
                if not in_frame:
                    self.ev["hl"].append(self.cycle)
            if int(d.m_axis_tvalid.value) and not out_frame:
                self.ev["o0"].append(self.cycle)
                out_frame = True
            if int(d.m_axis_tvalid.value) and int(d.m_axis_tready.value) and \
                    int(d.m_axis_tlast.value):
                self.ev["ol"].append(self.cycle)
                out_frame = False
            b = int(d.s_axil_bvalid.value)
            if b and not bprev:
                self.ev["b"].append(self.cycle)
            bprev = b
            if not int(d.aresetn.value) or self.frame_restart:
                in_frame = self.frame_restart = False
                out_frame = out_frame and int(d.aresetn.value)

    def clear_events(self):
        for v in self.ev.values():
            v.clear()

    # ---- receiving and checking ----------------------------------------------------------
    async def collect(self, count, budget):
        """Up to `count` result frames within `budget` cycles (then `settle` more, to see
        any beyond)."""
        got = []
        end = self.cycle + budget
        while len(got) < count and self.cycle < end:
            while not self.sink.empty() and len(got) < count:
                got.append(to_words(bytes(self.sink.recv_nowait().tdata)))
            if len(got) < count:
                await ClockCycles(self.dut.aclk, 8)
        return got

    async def settle(self, cycles=64):
        """Wait; any result frame that comes now was not expected (a duplicate)."""
        await ClockCycles(self.dut.aclk, cycles)
        extra = []
        while not self.sink.empty():
            extra.append(to_words(bytes(self.sink.recv_nowait().tdata)))
        return extra

    def check(self, got, expect, what):
        """Compare received result frames with the expected ones (same order) -> number of
        the expected ones that arrived right."""
        seqs_exp = [e[0] & 0xFFFF for e in expect]
        seqs_got = [g[0] & 0xFFFF if g else None for g in got]
        ok = 0
        for idx, g in enumerate(got):       # length, magic and checksum; then without it
            try:
                got[idx] = self.open_result(g, self.n)
            except ValueError as e:
                self.stats["mismatches"] += 1
                self.error(f"{what}: {e}")
                got[idx] = g[:-1]
        # positional match on the seq order
        k = 0
        matched = []
        for g in got:
            s = g[0] & 0xFFFF if g else None
            j = next((j for j in range(k, len(expect)) if seqs_exp[j] == s), None)
            if j is None:
                if s in seqs_exp[:k]:
                    self.stats["duplicated" if seqs_got.count(s) > seqs_exp.count(s)
                               else "reordered"] += 1
                else:
                    self.stats["mismatches"] += 1
                self.error(f"{what}: unexpected result seq {s} (expected {seqs_exp[k:k+3]})")
                continue
            if j > k:
                self.stats["reordered" if any(x in seqs_got for x in seqs_exp[k:j])
                           else "lost"] += j - k
                self.error(f"{what}: seqs {seqs_exp[k:j]} skipped before {s}")
            e = expect[j]
            cyc = g[self.cw] if len(g) > self.cw else None
            gg = self._without_cycles(g)
            if gg != e:
                self.stats["mismatches"] += 1
                self.error(f"{what}: seq {s}: rtl {gg} model {e}")
            else:
                ok += 1
                self.last_cycles = cyc
                self.sticky |= e[1 + self.n]
                grp = e[-1]
                for g_ in range(3):
                    if grp >> g_ & 1:
                        self.upd[g_] += 1
                    else:
                        self.skp[g_] += 1
            matched.append(j)
            k = j + 1
        if k < len(expect):
            self.stats["lost"] += len(expect) - k
            self.error(f"{what}: {len(expect) - k} result frames missing (seqs "
                       f"{seqs_exp[k:k+5]})")
        self.stats["steps"] += ok
        self.c["steps"] += ok
        return ok

    async def check_counters(self, what, full=False):
        lo = await self.rd("STEPS")
        hi = await self.rd("STEPS", 1)
        regs = {"steps": hi << 32 | lo, "dropped": await self.rd("DROPPED_FRAMES"),
                "checksum": await self.rd("CHECKSUM_ERRORS"),
                "lost": await self.rd("LOST_STEPS"), "trips": await self.rd("WATCHDOG_TRIPS")}
        for k, v in regs.items():
            if v != self.c[k]:
                self.error(f"{what}: {k} register {v}, testbench {self.c[k]}")
                self.c[k] = v
        status = await self.rd("STATUS")
        want = self.sticky
        if (status & ~self.busy_bit) != want:
            self.error(f"{what}: STATUS {status:#x}, testbench {want:#x}")
        if status & self.busy_bit:
            self.error(f"{what}: STATUS.BUSY with nothing in flight")
        if self.c["steps"] and self.last_cycles is not None:
            last = await self.rd("CYCLES_LAST")
            if last != self.last_cycles:
                self.error(f"{what}: CYCLES_LAST {last}, last frame's {self.last_cycles}")
        if full:
            for g in range(3):
                u, s = await self.rd("UPDATES", g), await self.rd("SKIPS", g)
                if (u, s) != (self.upd[g], self.skp[g]):
                    self.error(f"{what}: group {g} UPDATES/SKIPS {u}/{s}, testbench "
                               f"{self.upd[g]}/{self.skp[g]}")
                    self.upd[g], self.skp[g] = u, s
        if self.rng.random() < 0.2 and self.sticky:           # clear the sticky bits
            await self.wr("STATUS", self.sticky)
            self.sticky = 0

    def count(self, table, kind, by=1):
        table[kind] = table.get(kind, 0) + by

    # ---- events --------------------------------------------------------------------------
    async def batch(self):
        B = self.rng.randint(1, 8)
        w = self.states(B)
        frames = []
        for b in range(B):
            frames.append(self.frame_of(w, b, self.seq))
            self.seq += 1
        sends = [[f] for f in frames]                  # beats lists per host frame
        reads = list(frames)                           # what the accelerator reads
        fault = None
        if self.faults and self.rng.random() < self.fault_rate:
            fault = self.rng.choice(self.FRAME_FAULTS)
            k = self.rng.randrange(B)
            if fault == "cut_no_tlast":
                if k == B - 1:                         # a frame must follow the cut one
                    extra = self.frame_of(self.states(1), 0, self.seq)
                    self.seq += 1
                    frames.append(extra)
                    sends.append([extra])
                    reads.append(extra)
                    B += 1
                cut = self.rng.randrange(1, len(frames[k]))
                sends[k] = [("nolast", frames[k][:cut])]
                reads[k] = reads[k + 1] = None         # merged into one malformed frame
            else:
                sends[k], reads[k] = self.corrupt(frames[k], fault)
            self.count(self.injected, self.label(fault))
        clean_carry = copy.deepcopy(self.carry) if fault and fault.startswith(
            ("flip_q", "flip_dq", "flip_t", "stuck")) else None
        live = [r for r in reads if r is not None]
        expect, out = self.model(live, self.carry)
        if self.trajectory and out is not None:        # how the segment's time was hit
            self.stats["trajectory_steps"] += len(live)
            self.stats["expired_steps"] += int(np.sum(out.expired))
            self.stats["early_steps"] += int(np.sum(out.early))
        for s in sends:
            for beats in s:
                if isinstance(beats, tuple):
                    await self.send_no_tlast(beats[1])
                else:
                    await self.source.send(AxiStreamFrame(to_bytes(beats)))
        self.stats["frames_sent"] += B
        got = await self.collect(len(expect), 3000 + 1500 * B)
        while not self.source.idle():      # a dropped frame at the end may still be going in
            await ClockCycles(self.dut.aclk, 8)
        got += await self.settle()
        self.check(got, expect, f"batch of {B} ({fault or 'clean'})")
        drops = sum(1 for r in reads if r is None) - (1 if fault == "cut_no_tlast" else 0)
        self.c["dropped"] += drops
        if drops:
            self.sticky |= self.fe_bit
        if fault:
            self.classify(fault, frames, reads, live, expect, clean_carry)
        self.stats["batches"] += 1
        await self.check_counters(f"after batch {self.stats['batches']}",
                                  full=self.stats["batches"] % 4 == 0)

    def label(self, fault):
        """A fault's name in the report: trajectory-mode ones prefixed traj_ (a target fault
        then hits the tick word: traj_flip_tick, traj_stuck_tick)."""
        if not self.trajectory:
            return fault
        return "traj_" + fault.replace("_target", "_tick")

    def classify(self, fault, frames, reads, live, expect, clean_carry):
        """How the fault showed (the testbench's expectation was already checked)."""
        name = self.label(fault)
        if fault in ("flip_magic", "short", "long", "cut_no_tlast"):
            self.count(self.detected, f"{name}:FRAME_ERROR (dropped, counted)")
            return
        if any(r is None for r in reads):       # a value fault the checksum caught
            self.count(self.detected, f"{name}:{self.hit}checksum (dropped, counted)")
            return
        if fault == "flip_seq":
            self.count(self.detected, f"{name}:seq check (host)")
            return
        # a value fault past the checksum: the step the accelerator ran vs the clean one
        k = next(j for j, (f, r) in enumerate(zip(frames, reads)) if r is not None and f != r) \
            if any(r is not None and f != r for f, r in zip(frames, reads)) else None
        if k is None:
            self.count(self.detected, f"{name}:no change (stuck bit already there)")
            return
        clean, _ = self.model([f for f in frames], clean_carry)
        bad, good = expect[k], clean[k]
        fl = 1 + self.n
        key = f"{name}:{self.hit}"
        if bad[fl] & ~good[fl]:
            self.count(self.detected, f"{key}result flag")
        elif bad[1:fl] != good[1:fl] or bad[-1] != good[-1]:
            self.count(self.detected, f"{key}undetectable (torque changed, no flag)")
        else:
            self.count(self.detected, f"{key}masked (same result)")

    def new_segment(self):
        """A packed segment from near the arm's pose, timed against the host's tick: usually
        live through the next batch, sometimes ending inside it (expired) or starting after
        its first ticks (early). None if pack_segment refused ten tries."""
        from golden.fixed.taskspace.trajectory import CONTROL_PERIOD, pack_segment
        from golden.numerics import make_targets
        from golden.trajectory import Segment
        from golden.tsctc import terms
        robot = self.robot
        q = self.q if self.q is not None else robot.random_states(1, self.nrng)[0][0]
        p0, R0, _, _ = make_targets(robot, terms(robot, q[None], np.zeros((1, self.n))),
                                    self.nrng)
        for _ in range(10):
            T = self.rng.uniform(0.05, 0.5)
            ticks = T / CONTROL_PERIOD
            start = self.rng.choice((self.rng.uniform(0, ticks - 8),        # live
                                     ticks - self.rng.uniform(0, 8),        # ends inside
                                     -self.rng.uniform(0, 4)))              # starts later
            axis = self.nrng.normal(size=3)
            try:
                return pack_segment(Segment(
                    t0=(self.tick - start) * CONTROL_PERIOD, duration=T, p0=p0[0], R0=R0[0],
                    pos=self.nrng.normal(scale=0.1 * T, size=(3, 4)),
                    axis=axis / np.linalg.norm(axis),
                    angle=self.nrng.normal(scale=0.3 * T, size=4)))
            except ValueError:
                continue
        return None

    async def trajectory_batch(self):
        """A batch in trajectory mode: a new segment through the SEGMENT registers, CONTROL.
        TRAJECTORY set, then state frames of (q, dq, tick) (faults as in host mode: the tick
        word takes a target fault's place), the model's targets the fixed trajectory model's
        at each tick; CONTROL back to host targets after."""
        from golden.fixed.taskspace.trajectory import SEGMENT_WORDS
        self.segment = self.new_segment()
        if self.segment is None:
            return await self.batch()
        for k, name in enumerate(SEGMENT_WORDS):    # the last word commits the segment
            await self.wr("SEGMENT", self.segment[name], k)
        await self.wr("CONTROL", self.control_word(trajectory=True))
        self.trajectory = True
        try:
            await self.batch()
        finally:
            self.trajectory = False
        await self.wr("CONTROL", self.control_word())
        self.stats["trajectory_batches"] += 1

    async def send_no_tlast(self, words):
        """Drive s_axis by hand (the source idle): the words, TLAST never set."""
        d = self.dut
        while not self.source.empty() or self.source.active:
            await RisingEdge(d.aclk)
        for word in words:
            d.s_axis_tdata.value = word
            d.s_axis_tlast.value = 0
            d.s_axis_tvalid.value = 1
            await RisingEdge(d.aclk)
            while not int(d.s_axis_tready.value):
                await RisingEdge(d.aclk)
        d.s_axis_tvalid.value = 0

    async def config(self):
        """Random register writes between steps; the model follows."""
        ts, gm = self.ts, self.gate_model
        opts = self.opts
        for _ in range(self.rng.randint(1, 4)):
            what = self.rng.choice(("kp", "kv", "damping", "threshold", "gate", "rate", "kn",
                                    "law", "gravity_free", "watchdog"))
            raw = what in ("kp", "kv", "kn", "damping") and self.faults
            if raw and self.rng.random() < 0.3:
                await self.raw_config(what)
                opts = self.opts
            elif what in ("kp", "kv"):
                k = self.rng.randrange(6)
                hi = 800.0 if what == "kp" else 80.0
                value = int(ts.GAIN.to_fixed(self.rng.uniform(0.0, hi))[0])
                getattr(self, what)[k] = value
                await self.wr(what.upper(), value, k)
            elif what == "damping":
                self.damping = int(ts.damping_fixed(self.rng.uniform(0.0, 0.05), 1)[0])
                await self.wr("DAMPING", self.damping)
            elif what == "threshold":
                opts = dataclasses.replace(opts, threshold=gm.threshold_word(
                    self.rng.choice((0.0, 0.001, 0.003, 0.01, 0.05))))
                await self.wr("THRESHOLD", opts.threshold)
            elif what == "rate":
                rate = 0 if self.rng.random() < 0.4 else \
                    int(self.rng.uniform(0.2, 30.0) * 2 ** ts.TORQUE.frac)
                opts = dataclasses.replace(opts, rate=rate)
                await self.wr("RATE_LIMIT", rate)
            elif what == "kn":
                kn = 0 if self.rng.random() < 0.5 else \
                    int(ts.GAIN.to_fixed(self.rng.uniform(0.0, 10.0))[0])
                opts = dataclasses.replace(opts, kn=kn)
                await self.wr("KN", kn)
            elif what == "watchdog":
                self.watchdog = self.rng.choice((1024, 2048, 4096, 8192))
                await self.wr("WATCHDOG", self.watchdog)
            else:
                if what == "gate":
                    opts = dataclasses.replace(opts, gate=not opts.gate)
                elif what == "law":
                    opts = dataclasses.replace(opts, law=self.rng.choice(ts.LAWS))
                else:
                    opts = dataclasses.replace(opts, gravity_free=not opts.gravity_free)
                self.opts = opts
                await self.wr("CONTROL", self.control_word())
            self.opts = opts
            self.stats["config_writes"] += 1
        back = await self.rd("WATCHDOG")
        if back != self.watchdog:
            self.error(f"WATCHDOG reads {back}, written {self.watchdog}")

    async def raw_config(self, what):
        """A KP, KV, KN or DAMPING word written raw (any 32 bits, as a host past the driver's
        checks could): the slave keeps it saturated to the register's limits (Register.clamp)
        and sets the sticky STATUS.CONFIG_SAT if it had to; the model follows the kept word."""
        reg = self.reg[what.upper()]
        k = self.rng.randrange(reg.count)
        bits = self.rng.choice((self.rng.getrandbits(32), -self.rng.randrange(1, 1 << 20),
                                self.rng.randrange(1 << 30, 1 << 31)))
        kept, saturated = reg.clamp(bits)
        value = reg.value_of(kept)
        await self.wr(what.upper(), bits & MASK, k)
        if what in ("kp", "kv"):
            getattr(self, what)[k] = value
        elif what == "damping":
            self.damping = value
        else:
            self.opts = dataclasses.replace(self.opts, kn=value)
        if saturated:
            self.sticky |= self.sat_bit
        self.count(self.injected, f"raw_{what}")
        self.count(self.detected, f"raw_{what}:" + ("saturated to its limit, STATUS.CONFIG_SAT"
                                                    if saturated else "within its limits, kept"))
        if await self.rd(what.upper(), k) != kept:
            self.error(f"{what.upper()}[{k}] reads back {await self.rd(what.upper(), k):#x}, "
                       f"kept {kept:#x} for {bits & MASK:#x} written")

    async def soft_reset(self):
        await self.wr("CONTROL", self.control_word(soft=True))
        self.new_epoch()
        self.stats["soft_resets"] += 1

    async def areset(self):
        d = self.dut
        d.aresetn.value = 0
        await ClockCycles(d.aclk, self.rng.randint(2, 6))
        d.aresetn.value = 1
        await ClockCycles(d.aclk, 2)
        self.reset_config()
        self.stats["aresets"] += 1

    async def hang(self):
        """A step that never finishes: a frame cut short without TLAST and nothing after, or a
        whole trajectory-mode frame with no segment loaded (it waits in admission forever). The
        watchdog must trip within WATCHDOG cycles (+ slack), count the lost frame and set
        STATUS.WATCHDOG; the next batch must be right again (the model starts from reset)."""
        kind = self.rng.choice(("hang_cut_frame", "hang_no_segment"))
        self.count(self.injected, kind)
        w = self.states(1)
        frame = self.frame_of(w, 0, self.seq)
        self.seq += 1
        self.clear_events()
        if kind == "hang_cut_frame":
            await self.send_no_tlast(frame[:self.rng.randrange(1, len(frame))])
        else:
            await self.soft_reset()                    # the segment is forgotten
            await self.wr("CONTROL", self.control_word(trajectory=True))
            from hw.host.frames import state_frame
            traj = state_frame(frame[0] & 0xFFFF, {"q": w["q"][0], "dq": w["dq"][0],
                                                  "tick": [0]}, self.n, True)
            await self.source.send(AxiStreamFrame(to_bytes(traj)))
        start = self.cycle
        self.stats["frames_sent"] += 1
        while self.c["trips"] == (await self.rd("WATCHDOG_TRIPS")) and \
                self.cycle - start < self.watchdog + 4000:
            await ClockCycles(self.dut.aclk, 256)
        waited = self.cycle - start
        if kind == "hang_no_segment":
            await self.wr("CONTROL", self.control_word())
        got = await self.settle()
        if got:
            self.stats["duplicated"] += len(got)
            self.error(f"{kind}: {len(got)} result frames for a hung step")
        trips = await self.rd("WATCHDOG_TRIPS")
        if trips != self.c["trips"] + 1:
            self.error(f"{kind}: WATCHDOG_TRIPS {trips} after a hang (was {self.c['trips']}),"
                       f" waited {waited} cycles, bound {self.watchdog}")
        else:
            self.count(self.detected, f"{kind}:watchdog (trip, LOST_STEPS, STATUS.WATCHDOG)")
        self.c["trips"] = trips
        self.c["lost"] += 1
        self.frame_restart = True          # a frame cut without TLAST ended by the trip
        self.sticky |= self.wd_bit
        self.new_epoch()
        await self.check_counters(f"after {kind}")

    async def timed_reset(self):
        """One frame and a reset (SOFT_RESET over the bus, or aresetn) at a random time in
        the step's life; the phase it hit is measured from the handshakes."""
        kind = self.rng.choice(("soft", "soft", "aresetn"))
        w = self.states(1)
        frame = self.frame_of(w, 0, self.seq)
        self.seq += 1
        expect, _ = self.model([frame], copy.deepcopy(self.carry))
        total = len(frame) + self.last_latency + self.W + 40
        delay = self.rng.randrange(0, total)
        self.clear_events()
        before = dict(self.c)
        await self.source.send(AxiStreamFrame(to_bytes(frame)))
        t0 = self.cycle
        await ClockCycles(self.dut.aclk, delay)
        if kind == "soft":
            await self.wr("CONTROL", self.control_word(soft=True))
            at = self.ev["b"][-1] if self.ev["b"] else self.cycle
        else:
            at = self.cycle + 1
            await self.areset()
        self.stats["frames_sent"] += 1
        got = await self.collect(1, 3000)
        got += await self.settle(200)
        phase = self.phase_of(at)
        self.count(self.phase_hits, f"{kind}:{phase}")
        self.count(self.injected, f"reset_{kind}:{phase}")
        arrived = [g for g in got if (g[0] & 0xFFFF) == (frame[0] & 0xFFFF)]
        if len(got) > 1 or len(arrived) != len(got):
            self.stats["duplicated"] += max(0, len(got) - 1)
            self.error(f"reset {kind} in {phase}: {len(got)} result frames")
        before_frame = phase == "before the frame"
        if before_frame:                       # the step ran after the reset, from reset
            self.new_epoch()                   # (aresetn: areset() reset the mirror too)
            ran = self.ts.Carry(self.n)
            expect, _ = self.model([frame], ran)
            if arrived:
                self.carry = ran
            elif kind == "soft":
                self.error("a SOFT_RESET before the frame's header lost the frame")
        if arrived:
            self.check(arrived[:1], expect, f"reset {kind} in {phase}")
            outcome = "result right"
        else:
            outcome = "step discarded"
        if kind == "soft":
            self.stats["soft_resets"] += 1
            lost = await self.rd("LOST_STEPS")
            dropped = await self.rd("DROPPED_FRAMES")
            dl, dd = lost - before["lost"], dropped - before["dropped"]
            unanswered = 0 if arrived else 1
            # every unanswered frame shows in LOST_STEPS or DROPPED_FRAMES, never silently
            if unanswered and not (dl or dd):
                self.error(f"reset in {phase}: the frame vanished without a count")
            if dl > unanswered or dd > 1:
                self.error(f"reset in {phase}: LOST_STEPS +{dl}, DROPPED_FRAMES +{dd} for "
                           f"{unanswered} unanswered")
            self.c["lost"], self.c["dropped"] = lost, dropped
            # CHECKSUM_ERRORS is predicted unchanged: the rest of a cut frame, read as a new
            # one, is shorter than a frame, and FrameIn counts a checksum error only in a
            # frame of the right length (check_counters compares it)
            if dd:
                self.sticky |= self.fe_bit
            how = "+".join(x for x, d in (("LOST_STEPS", dl), ("DROPPED_FRAMES", dd)) if d)
            self.count(self.detected, f"reset_soft:{phase}:{outcome}"
                       + (f" (counted in {how})" if how else ""))
            if not before_frame:
                self.new_epoch()
        else:
            self.count(self.detected, f"reset_aresetn:{phase}:{outcome} (host's own reset)")
            if not before_frame:               # a result before the reset: zeroed since
                self.reset_counts()
                self.new_epoch()
        await self.check_counters(f"after a reset {kind} in {phase}")

    def _without_cycles(self, words):
        """A result frame's words (checksum off) with the cycles word 0, as the model has it."""
        g = list(words)
        if len(g) > self.cw:
            g[self.cw] = 0
        return g

    def _same(self, got, expect):
        """A received result frame equals the model's (cycles word aside), no side effect."""
        try:
            return self._without_cycles(self.open_result(list(got), self.n)) == expect
        except ValueError:
            return False

    async def burst_reset(self):
        """Several frames back to back (2 .. 4) and a SOFT_RESET at a random time among them:
        several steps in flight, queued or half read when it comes. Frame k's header is beat
        k L of the stream (the monitor's beat times), so the frames whose header came after
        the reset must all be answered, in order, from the reset state (the fresh chain from
        the first of them, m); those before it are answered from the old state as a prefix
        0 .. j-1 or lost; the m - j lost ones each show in LOST_STEPS (at most m - j) or, for
        the one cut in admission, in DROPPED_FRAMES (at most one more). A reset within
        SLACK cycles of a header leaves that frame's side open (the reset pulse is placed
        from the write response, to a cycle or two)."""
        SLACK = 4
        B = self.rng.randint(2, 4)
        w = self.states(B)
        frames = [self.frame_of(w, b, self.seq + b) for b in range(B)]
        self.seq += B
        L = len(frames[0])
        old, _ = self.model(frames, copy.deepcopy(self.carry))
        fresh = {}                  # m -> (frames m .. from the reset state, the carry after)
        for m in range(B + 1):
            carry = self.ts.Carry(self.n)
            fresh[m] = (self.model(frames[m:], carry)[0], carry)
        # half the time while the frames go in (a reset among their headers), else anywhere
        # in their life
        total = (B * L + 8 if self.rng.random() < 0.5
                 else B * (L + self.last_latency) + self.W + 40)
        delay = self.rng.randrange(0, total)
        self.clear_events()
        before = dict(self.c)
        for f in frames:
            await self.source.send(AxiStreamFrame(to_bytes(f)))
        await ClockCycles(self.dut.aclk, delay)
        await self.wr("CONTROL", self.control_word(soft=True))
        at = self.ev["b"][-1] if self.ev["b"] else self.cycle
        self.stats["frames_sent"] += B
        got = await self.collect(B, 3000 + 1500 * B)
        while not self.source.idle():
            await ClockCycles(self.dut.aclk, 8)
        got += await self.settle(200)
        heads = [self.ev["beats"][k * L] if k * L < len(self.ev["beats"]) else None
                 for k in range(B)]
        lo = sum(1 for h in heads if h is not None and h < at - SLACK)
        hi = sum(1 for h in heads if h is not None and h <= at + SLACK)
        seqs = [f[0] & 0xFFFF for f in frames]
        idx = [seqs.index(g[0] & 0xFFFF) if (g[0] & 0xFFFF) in seqs else None for g in got]
        split = None                      # (j, m): old prefix 0 .. j-1, fresh chain m ..
        for p in range(len(got) + 1):
            j, m = p, (idx[p] if p < len(got) else B)
            if m is None or not lo <= m <= hi or j > m:
                continue
            if idx != list(range(j)) + list(range(m, B)):
                continue
            if all(self._same(got[k], old[k]) for k in range(j)) and all(
                    self._same(got[p + k], e) for k, e in enumerate(fresh[m][0])):
                split = (j, m)
                break
        self.stats["soft_resets"] += 1
        self.count(self.injected, f"reset_soft:burst of {B}")
        if split is None:
            self.stats["mismatches"] += 1
            self.error(f"burst of {B}, SOFT_RESET at {at} (headers {heads}): result seqs "
                       f"{[g[0] & 0xFFFF for g in got]} fit no old prefix + fresh chain "
                       f"(sent {seqs})")
            self.check(got, old, f"burst of {B}")          # counts what it can
            self.new_epoch()
        else:
            j, m = split
            self.check(got[:j], old[:j], f"burst of {B}, before the reset")
            self.new_epoch()
            self.check(got[j:], fresh[m][0], f"burst of {B}, after the reset")
            self.carry = fresh[m][1]
            lost = await self.rd("LOST_STEPS")
            dropped = await self.rd("DROPPED_FRAMES")
            dl, dd = lost - before["lost"], dropped - before["dropped"]
            if dl > m - j or dd > 1 or dl + dd < m - j:
                self.error(f"burst of {B}, SOFT_RESET: LOST_STEPS +{dl}, DROPPED_FRAMES +{dd} "
                           f"for {m - j} unanswered")
            self.c["lost"], self.c["dropped"] = lost, dropped   # CHECKSUM_ERRORS: timed_reset
            if dd:
                self.sticky |= self.fe_bit
            self.count(self.detected, f"reset_soft:burst of {B}: {j} answered before, "
                       f"{m - j} lost, {B - m} after")
        await self.check_counters(f"after a burst of {B} and a SOFT_RESET")

    def phase_of(self, at):
        ev = self.ev
        h0 = ev["h0"][0] if ev["h0"] else None
        hl = ev["hl"][0] if ev["hl"] else None
        o0 = ev["o0"][0] if ev["o0"] else None
        ol = ev["ol"][0] if ev["ol"] else None
        if h0 is None or at < h0:
            return "before the frame"
        if hl is None or at <= hl:
            return "admission (frame being read)"
        s = at - (hl + 1)
        if o0 is None or at < o0:
            if s < self.poses:
                return "dataflow (poses)"
            if s < self.h:
                return "task-space chain"
            return "tail"
        if ol is None or at <= ol:
            return "output framing"
        return "after the result"

    @property
    def last_latency(self):
        return self.last_cycles or 400


@cocotb.test()
async def soak(dut):
    seed = seed_from_env()
    steps = int(os.environ.get("CORKI_SOAK_STEPS", "200"))
    faults = os.environ.get("CORKI_SOAK_FAULTS", "0") == "1"
    phases = tuple(int(x) for x in os.environ.get("CORKI_SOAK_PHASES", "80,200").split(","))
    progress = os.environ.get("CORKI_SOAK_PROGRESS")
    S = Soak(dut, seed, faults, phases)
    rng = S.rng
    cocotb.start_soon(Clock(dut.aclk, 10, unit="ns").start())
    dut.aresetn.value = 0
    dut.s_axis_tvalid.value = 0
    S.master = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axil"), dut.aclk, dut.aresetn,
                             reset_active_level=False)
    S.source = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis"), dut.aclk, dut.aresetn,
                               reset_active_level=False)
    S.sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis"), dut.aclk, dut.aresetn,
                           reset_active_level=False)
    for ch in (S.master.write_if.aw_channel, S.master.write_if.w_channel,
               S.master.write_if.b_channel, S.master.read_if.ar_channel,
               S.master.read_if.r_channel):
        ch.set_pause_generator(varying_pauses(random.Random(rng.getrandbits(32))))
    S.source.set_pause_generator(varying_pauses(random.Random(rng.getrandbits(32))))
    S.sink.set_pause_generator(varying_pauses(random.Random(rng.getrandbits(32)), 200))
    cocotb.start_soon(S.monitor())
    await ClockCycles(dut.aclk, 4)
    dut.aresetn.value = 1
    await ClockCycles(dut.aclk, 2)
    t0 = time.time()
    events = ["batch"] * 11 + ["trajectory"] * 3 + ["config"] * 3 + ["soft", "areset"]
    if faults:
        events += ["hang", "timed_reset", "timed_reset", "burst_reset"]
    while S.stats["steps"] < steps:
        ev = rng.choice(events)
        if ev == "batch":
            await S.batch()
        elif ev == "trajectory":
            await S.trajectory_batch()
        elif ev == "config":
            await S.config()
        elif ev == "soft":
            await S.soft_reset()
            await S.check_counters("after SOFT_RESET", full=True)
        elif ev == "areset":
            if rng.random() < 0.3:
                await S.areset()
                await S.check_counters("after aresetn", full=True)
        elif ev == "hang":
            await S.hang()
        elif ev == "burst_reset":
            await S.burst_reset()
        else:
            await S.timed_reset()
        if progress:
            with open(progress, "w") as fh:
                fh.write(f"{S.stats['steps']}\n")
    await S.check_counters("at the end", full=True)
    summary = dict(seed=seed, faults=faults, **S.stats, injected=S.injected,
                   detected=S.detected, phases=dict(poses=S.poses, h=S.h),
                   wall_s=round(time.time() - t0, 1), cycles=S.cycle, errors=S.errors)
    out = os.environ.get("CORKI_SOAK_OUT")
    if out:
        with open(out, "w") as fh:
            json.dump(summary, fh, indent=1, sort_keys=True)
    print("CORKI_SOAK " + json.dumps({k: v for k, v in summary.items() if k != "errors"}))
    bad = {k: S.stats[k] for k in ("lost", "duplicated", "reordered", "mismatches",
                                   "counter_errors") if S.stats[k]}
    assert not bad, f"soak failures {bad}: " + "\n".join(S.errors[:20])
