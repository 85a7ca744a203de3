"""Task-space circuits (paper Sec. 4.2, yellow blocks) and one whole TS-CTC step in RTL.

    TaskSpaceUnit   the task-space program (golden/fixed/taskspace/control_step.py: Jacobian,
                    mass matrix, both LDL^T factorisations, J M^-1 J^T, Lambda, bias force, control law,
                    J^T F) scheduled by hw/datapath/engine.py onto MAC lanes and one reciprocal lane
    ControlStep     the top: Dataflow -> gather (link poses from the scratchpad) ->
                    TaskSpaceUnit -> StepResult (hw/taskspace/output.py: the OutputStage,
                    the clamps and limits, joined with the step's stamp); the approximation gate
                    (hw/taskspace/gate.py) picks the programs each step runs; its
                    sequencing is hw/taskspace/step_sequencer.py's StepSequencer

Bit-accurate model: golden.fixed.taskspace.control_step.run_taskspace on golden.fixed.dataflow.top's
outputs (the same program: a mismatch is a hardware bug, never a drift between two copies).
"""
from amaranth.hdl import Array, Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.taskspace import gate as gate_model
from golden.fixed.taskspace import control_step as model
from golden.fixed.datapath.formats import FLAG_BITS, WORD
from hw import registry
from hw.dataflow.top import POSE_WORDS, Dataflow
from hw.datapath.engine import DataflowUnit
from hw.datapath.lanes import step_lanes
from hw.taskspace.gate import COUNTER_BITS, GateUnit, factors_layout
from hw.taskspace.output import (GROUP_BITS, STAMP_BITS, StepResult, output_stage_registers,
                                 stamp_layout, step_result_layout)
from hw.taskspace.step_sequencer import StepSequencer
from hw.dataflow.sequencer import clamp
# TARGET_WORDS: a step's target words, those of the trajectory unit's output (one list)
from hw.taskspace.trajectory import TARGET_WORDS, TrajectoryUnit, segment_layout

# (full lanes, constant lanes) of the task-space unit, from hw.registry (its docstring
# counts the DSP48E1), plus one reciprocal lane (hw.datapath.reciprocal).
DEFAULT_LANES = registry.UNITS["taskspace"].lanes
# Read ports of each task-space register bank (hw/datapath/regfile.py, shared read ports): the
# three read addresses of one RAM32M / RAM64M, so a bank is one set of LUT-RAM instead of a
# copy per operand port that reads it (docs/RESULTS.md: +1 cycle on a full step, -8k LUT-RAM).
READ_PORTS = 3
# The words the gather writes per link (input banks, TaskSpaceUnit link_banks): its pose
# words as the scratchpad holds them, then its joint velocity.
LINK_WORDS = (*POSE_WORDS, "dq")
# The configuration ports a step takes as they were at its acceptance (ControlStep).
CONFIG = ("kp", "kv", "damping", "kn")


class TaskSpaceUnit(DataflowUnit):
    """The task-space program as one engine unit.

    Ports (hw/datapath/engine.py contract): i {meta, the program's inputs
    (golden.fixed.taskspace.control_step. input_formats order, 32-bit words)}; o {meta,
    `self.out_fields`: the registers behind tau, J, M, Lambda, hx, F
    (golden.fixed.taskspace.control_step.output_registers), each as wide as its format}. meta.link
    is the program: FULL (the poses-time chain: every group; inputs: link poses, damping, targets,
    dq, gains, kn), or a gated step's "always" (the same inputs), its updated groups' segments and
    "post" (no inputs), then TAIL + law index (golden.fixed.taskspace.control_step.LAWS; inputs dx,
    dJdq, h), all on the same registers (a skipped group's stay as its last update left them); each
    item writes only its program's inputs and yields an output item (the tail's carries the step's
    results). Latency of item k: sched.lengths[k] + LAT_SLOTS + 1 cycles from accept to o.valid; one
    item at a time. meta.flags gains FLAG_OVERFLOW (a statement saturated) and FLAG_PIVOT.
    read_ports: read ports per register bank (READ_PORTS, or None: a copy of each bank per
    operand port that reads it; hw/datapath/regfile.py).
    link_banks (ControlStep's build): the per-link inputs, each link's pose words and joint
    velocity (banked_link_inputs; but those that are also outputs, with taps), live in input
    banks (hw/datapath/regfile.py), one per word (LINK_WORDS order), link i's at address i,
    written through bank_write while the poses are gathered, instead of being latched at
    accept: the producer writes them before the first item that reads them and not while an
    item issues (ControlStep's gather waits for `banks_free`). An operand port's multiplexer
    then spans a bank instead of each link's word."""

    def __init__(self, robot, lanes=DEFAULT_LANES, regfile="ram", read_ports=READ_PORTS,
                 taps=True, link_banks=False):
        self.program = model.build_program(robot)
        spec = model.unit_spec(self.program)
        # taps: every exposed register leaves in o (the testbenches compare J, M, Lambda, hx,
        # F with the model); without, only what the OutputStage reads, so the others are not
        # copied into flip-flops, an output register and the result (the schedule, the
        # register file and every result bit are the same either way)
        outs = model.output_registers(self.program)
        if not taps:
            needed = set(output_stage_registers(self.program))
            outs = [r for r in outs if r in needed]
        # The RAM register file's lanes (one writer lane per register) are chosen by the gated
        # step's programs first: FULL repeats their statements, and runs beside the dataflow's
        # later passes where a few slots more cost no cycle of the step.
        priority = [k for k in range(len(spec.programs)) if k != model.FULL] + [model.FULL]
        super().__init__(spec, len(spec.programs), self.program.inputs, outs,
                         lanes=lanes, overlap=False, allocate=True, regfile=regfile,
                         lane_priority=priority, read_ports=read_ports,
                         input_banks=(len(LINK_WORDS), robot.n) if link_banks else None)
        if link_banks:
            # (an exposed pose word, J's axis rows with taps, is captured with the outputs
            # from its register, so it stays one)
            self.banked_inputs = banked_link_inputs(
                robot.n, [f for f in self.program.inputs if f not in self.out_fields])


def link_field(i, word):
    """Task-space input name of link i's word `word` (LINK_WORDS: the pose words R00 .., p0
    .., then dq)."""
    if word == "dq":
        return f"dq_{i}"
    if word.startswith("R"):
        return model.link_R(i)[int(word[1])][int(word[2])]
    return model.link_p(i)[int(word[1])]


def banked_link_inputs(n, inputs) -> dict:
    """{input: (bank, address)} of the per-link words among `inputs` (the task-space
    program's): bank = the word's LINK_WORDS index, address = its link.
    TaskSpaceUnit(link_banks=True) keeps them in input banks. ControlStep writes them as it
    gathers a step's poses (and its dq, from the targets FIFO), and the gather of the next
    step waits until the unit issues no item (`StepSequencer.banks_free`: the tail of this
    step may read them still), while every item of the next step comes after its gather:
    so they stay put while read."""
    return {link_field(i, w): (k, i) for i in range(n) for k, w in enumerate(LINK_WORDS)
            if link_field(i, w) in inputs}


def step_layout(n):
    """One control step in: q[n] (ANGLE), dq[n] (JOINT_VEL), targets p_d[3] (POS), R_d[9]
    (ROT, row-major), dx_d[6] (LIN_VEL; ANG_VEL), ddx_d[6] (LIN_ACC; ANG_ACC) (used when
    the targets come from the host), tick (the control tick at which the trajectory unit
    evaluates its segment, when they come from it)."""
    return data.StructLayout({"q": data.ArrayLayout(signed(WORD), n),
                              "dq": data.ArrayLayout(signed(WORD), n),
                              **{k: data.ArrayLayout(signed(WORD), w)
                                 for k, w in TARGET_WORDS.items()},
                              "tick": data.ArrayLayout(signed(WORD), 1)})


class ControlStep(wiring.Component):
    """One whole TS-CTC step: state and targets in, clamped torques out.

    Ports:
        steps    In  stream step_layout(n)
        result   Out stream step_result_layout
        kp, kv   In  6 GAIN words each (per task axis), damping In DAMPING word, law In
                     (golden.fixed.taskspace.control_step.LAWS index), kn In GAIN word (null-space
                     damping): kp, kv, damping and kn sampled when a step is accepted (for its
                     items and its gate decision: a write while a step is in flight applies
                     from the next step, and an item's words hold while it waits), the law at
                     its first item, for all its tail items;
        gravity_free In, rate_limit In TORQUE word (0 or negative: off): the output stage's options
        segment  In  stream hw.taskspace.trajectory.segment_layout(): loads the trajectory unit
        targets_from In  0: a step's targets are its own words; 1: the trajectory unit's at
                     the step's tick (sampled at acceptance; the tail waits for them)
        busy     Out work in flight
    Flow (StepSequencer, hw/taskspace/step_sequencer.py; ControlStep muxes the data): a step
    enters the dataflow part (hw/dataflow/top.py) while no earlier step is still in it; its
    targets and dq wait in a FIFO, and its clamped q goes to the gate (decision 3 n + 4 cycles
    later). As soon as its link poses are in the scratchpad
    (Dataflow.poses_done, ~70 cycles before h) they are read (n + 1 cycles) and the first
    item {poses, damping, dq, gains, kn} starts FULL (every group updated) or
    "always", then the updated groups' segments and "post", one item after the other (the
    long chain: J, M, both factorisations, Lambda) beside the dataflow's velocity, force and
    torque passes. Then the tail: a FULL step's item {targets, dx, dJdq, h} (TAIL + law) once the
    dataflow result is valid; a gated step's part before h {targets, dx, dJdq} (TAIL_EE + law) as soon
    as the end-effector words are (Dataflow.ee_valid: its end-effector unit has one constant
    lane more for this, hw.datapath.lanes.step_lanes) and the rest {h} (TAIL_H + law) once the
    result is valid; the item that carries the step's results passes the OutputStage
    (golden.fixed.taskspace.control_step.step_programs lists them). `cycles` counts from the step's
    acceptance to its result being valid, `updated` is the gate's decision. Nothing is
    dropped or reordered under back-pressure (every stage is a stream; the only queues are
    lib.fifo FIFOs). gate / threshold / factors: the gate's enable, threshold and impact-factor
    words (hw/taskspace/gate.py; factors reset to the URDF's);
    updates / skips: its counters.
    taps (constructor): result.regs carries the task-space registers behind J, M, Lambda, hx
    and F (True, the default: the testbenches compare them with the model) or only those the
    output stage reads (False: hw/host/top.py, whose frames carry tau, flags, cycles and groups;
    the same cycles and result bits, fewer flip-flops).
    """

    def __init__(self, consts, lanes=None, ts_lanes=DEFAULT_LANES, pipelined=True, reuse=True,
                 read_ports=READ_PORTS, taps=True):
        self.consts = consts
        self.n = consts.n
        # pipelined / reuse: the dataflow part's ablation switches (hw/dataflow/top.py)
        self.dataflow = Dataflow(consts, lanes=step_lanes(consts.robot, lanes),
                                 pipelined=pipelined, reuse=reuse)
        # read_ports: read ports per task-space bank (TaskSpaceUnit; None: a copy of each
        # bank per operand port that reads it, the J^T-copy ablation's other side);
        # taps: result.regs holds every exposed task-space register (False: tau, gravity and
        # Lambda's diagonal only, what the accelerator behind the host bus needs)
        # link_banks: the link poses gathered here (and dq) go straight into the unit's
        # input banks
        self.tsu = TaskSpaceUnit(consts.robot, ts_lanes, read_ports=read_ports, taps=taps,
                                 link_banks=True)
        super().__init__({
            "steps": In(stream.Signature(step_layout(self.n))),
            "result": Out(stream.Signature(step_result_layout(self.tsu))),
            "kp": In(data.ArrayLayout(signed(WORD), model.TASK_AXES)),
            "kv": In(data.ArrayLayout(signed(WORD), model.TASK_AXES)),
            "damping": In(signed(WORD)),
            "law": In(range(len(model.LAWS))),
            "kn": In(signed(WORD)),
            "gravity_free": In(1),
            "rate_limit": In(signed(WORD)),
            "gate": In(1),
            "threshold": In(unsigned(gate_model.THRESHOLD.width)),
            "factors": In(factors_layout(self.n), init=[
                w for row in gate_model.factor_words(consts.robot)[0] for w in row]),
            "segment": In(stream.Signature(segment_layout())),
            "targets_from": In(1),
            "updates": Out(data.ArrayLayout(unsigned(COUNTER_BITS), len(GROUP_BITS))),
            "skips": Out(data.ArrayLayout(unsigned(COUNTER_BITS), len(GROUP_BITS))),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.dataflow = dfl = self.dataflow
        m.submodules.taskspace = tsu = self.tsu
        m.submodules.gate = gate = GateUnit(self.consts.robot)
        m.submodules.trajectory = traj = TrajectoryUnit()
        wiring.connect(m, wiring.flipped(self.segment), traj.segment)
        # kp, kv, damping, kn as the step was accepted
        config = Signal(data.StructLayout({k: getattr(self, k).shape() for k in CONFIG}))
        m.d.comb += [gate.enable.eq(self.gate), gate.threshold.eq(self.threshold),
                     gate.damping.eq(config.damping), gate.factors.eq(self.factors),
                     self.updates.eq(gate.updates),
                     self.skips.eq(gate.skips)]
        m.submodules.result = out = StepResult(tsu)
        m.d.comb += [out.gravity_free.eq(self.gravity_free), out.rate.eq(self.rate_limit)]
        tlay = self._targets_layout()
        m.submodules.targets = tq = fifo.SyncFIFO(width=tlay.size, depth=2)
        # {time, updated, expired, early}, written when its tail item carrying h starts
        m.submodules.stamps = sq = fifo.SyncFIFO(width=stamp_layout().size, depth=4)

        now = Signal(STAMP_BITS)
        m.d.sync += now.eq(now + 1)

        # The sequencing (admission, the pose gather, the items, the step's end) is its own
        # unit; here only the data: the words of each item, the targets, the stamps.
        m.submodules.sequencer = seq = StepSequencer(self.n)
        self._admit(m, seq, dfl, gate, traj, tq, sq, tlay)
        with m.If(seq.accept):
            m.d.sync += [getattr(config, k).eq(getattr(self, k)) for k in CONFIG]
        res, tout = dfl.result.payload, tlay(tq.r_data)
        latched, accepted_at, use_traj, held = self._gather(m, seq, dfl, traj, tout, now)
        self._item_words(m, latched, held, use_traj, res, tout, config)
        # Items (the sequencer picks the program: golden.fixed.taskspace.control_step.
        # step_programs); the tail item that takes the dataflow's result carries its flags.
        wiring.connect(m, gate.decision, seq.decision)
        ip = tsu.i.payload
        item1 = seq.item.payload.last
        m.d.comb += [seq.law.eq(self.law), seq.ee_valid.eq(dfl.ee_valid),
                     seq.result_valid.eq(dfl.result.valid),
                     ip.meta.link.eq(seq.item.payload.link),
                     ip.meta.flags.eq(Mux(item1, res.flags | Mux(use_traj, held.flags, 0), 0)),
                     tsu.i.valid.eq(seq.item.valid), seq.item.ready.eq(tsu.i.ready),
                     dfl.result.ready.eq(seq.result_ready), tq.r_en.eq(seq.result_ready),
                     sq.w_en.eq(seq.result_ready),
                     sq.w_data.eq(Cat(accepted_at, seq.updated, use_traj & held.expired,
                                      use_traj & held.early))]
        self._result(m, out, sq, now)
        m.d.comb += self.busy.eq(dfl.busy | seq.busy | tsu.busy | out.result.valid
                                 | gate.q.valid | ~gate.q.ready | traj.busy)
        return m

    def _targets_layout(self):
        """A step's words that wait in the targets FIFO: its targets and its dq."""
        return data.StructLayout({**{k: data.ArrayLayout(signed(WORD), w)
                                     for k, w in TARGET_WORDS.items()},
                                  "dq": data.ArrayLayout(signed(WORD), self.n)})

    def _admit(self, m, seq, dfl, gate, traj, tq, sq, tlay):
        """A step's admission (the sequencer decides it): its q and dq to the dataflow part,
        its clamped q to the gate, its targets and dq to the targets FIFO, its tick to the
        trajectory unit."""
        st = self.steps.payload
        m.d.comb += [seq.steps_valid.eq(self.steps.valid), seq.from_traj.eq(self.targets_from),
                     seq.room.eq(dfl.states.ready & tq.w_rdy & sq.w_rdy & gate.q.ready),
                     seq.tick_ready.eq(traj.tick.ready), self.steps.ready.eq(seq.steps_ready),
                     dfl.states.valid.eq(seq.accept), tq.w_en.eq(seq.accept),
                     gate.q.valid.eq(seq.accept), traj.tick.valid.eq(seq.tick_valid),
                     traj.tick.payload.tick.eq(st.tick[0])]
        for i in range(self.n):
            m.d.comb += [dfl.states.payload.q[i].eq(st.q[i]), dfl.states.payload.dq[i].eq(st.dq[i]),
                         gate.q.payload[i].eq(clamp(st.q[i], int(self.consts.q_min[i]),
                                                    int(self.consts.q_max[i]))[0])]
        tin = tlay(tq.w_data)
        for k in TARGET_WORDS:
            m.d.comb += getattr(tin, k).eq(getattr(st, k))
        m.d.comb += tin.dq.eq(st.dq)
    def _gather(self, m, seq, dfl, traj, tout, now):
        """The sequencer reads links 0 .. n-1 of the step's bank (1-cycle read); each link's
        words (LINK_WORDS: its pose words, and its dq from the targets FIFO's head, `tout`,
        which is this step's while it is gathered) go into the task-space unit's input banks
        (link i at address i). Also the step's acceptance time and the trajectory unit's
        targets, held once taken. -> (latched link words {input field: flip-flop}: those the
        banks do not hold, J's axis rows with taps; accepted_at, use_traj, held targets)."""
        bw = self.tsu.bank_write
        link = seq.gather_link
        dq = Array(self._joint_velocity(tout, i) for i in range(self.n))
        data = [*(dfl.pose_data[k] for k in range(len(POSE_WORDS))), dq[link]]
        m.d.comb += [bw.en.eq(seq.gather), bw.addr.eq(link)]
        m.d.comb += [bw.data[k].eq(word) for k, word in enumerate(data)]
        latched = {}
        for i in range(self.n):
            for k, w in enumerate(LINK_WORDS):
                f = link_field(i, w)
                if f in self.tsu.in_fields and f not in self.tsu.banked_inputs:
                    latched[f] = Signal(signed(WORD), name=f"latched_{f}")
                    with m.If(seq.gather & (link == i)):
                        m.d.sync += latched[f].eq(data[k])
        accepted_at = Signal(STAMP_BITS)
        m.d.comb += [dfl.pose_addr.eq(seq.pose_addr), seq.poses_done.eq(dfl.poses_done),
                     # no task-space item issues (reads the link banks): cycle by cycle,
                     # the last slot's read comes with the drain's first cycle
                     seq.banks_free.eq(~self.tsu.run & (self.tsu.drain == 0))]
        use_traj = seq.use_traj             # this step's targets come from the trajectory unit
        held = Signal(traj.targets.payload.shape())     # ... they are here once taken
        m.d.comb += [traj.targets.ready.eq(seq.targets_ready),
                     seq.targets_valid.eq(traj.targets.valid)]
        with m.If(traj.targets.valid & traj.targets.ready):
            m.d.sync += held.eq(traj.targets.payload)
        with m.If(seq.accept):
            m.d.sync += accepted_at.eq(now)
        return latched, accepted_at, use_traj, held

    def _item_words(self, m, latched, held, use_traj, res, tout, config):
        """The task-space items' input words but the banked link words: the first item's
        {latched link words, damping, gains, kn} (`config`: as at the step's acceptance);
        the tail's {dx, dJdq, h, targets (the step's own or the trajectory unit's)}."""
        n = self.n
        words = dict(latched)

        def target(field, k):
            return Mux(use_traj, getattr(held, field)[k], getattr(tout, field)[k])
        for k in range(3):
            words[f"pd_{k}"] = target("p_d", k)
            for c in range(3):
                words[f"Rd_{k}_{c}"] = target("R_d", 3 * k + c)
        for k in range(6):
            words[f"dx_{k}"], words[f"dJ_{k}"] = res.dx[k], res.dJdq[k]
            words[f"dxd_{k}"], words[f"ddxd_{k}"] = target("dx_d", k), target("ddx_d", k)
            words[f"kp_{k}"], words[f"kv_{k}"] = config.kp[k], config.kv[k]
        for i in range(n):
            words[f"h_{i}"] = res.h[i]
        words["damping"], words["kn"] = config.damping, config.kn
        ip = self.tsu.i.payload
        for f in self.tsu.in_fields:
            if f not in self.tsu.banked_inputs:
                m.d.comb += getattr(ip, f).eq(words[f])

    def _joint_velocity(self, tout, i):
        """Joint i's dq as the dataflow used it (clamped to the URDF's limit)."""
        vmax = int(self.consts.dq_max[i])
        return clamp(tout.dq[i], -vmax, vmax)[0]

    def _result(self, m, out, sq, now):
        """Task-space result (program 1's; program 0's output item is dropped) -> StepResult
        (the output stage, then the step's stamp joined: the result stream). Program 0's
        flags (a saturation, a pivot) are kept for the step's result."""
        tsu = self.tsu
        done_link = tsu.o.payload.meta.link      # the tail items that carry the step's result
        tail_out = ((done_link >= model.TAIL) & (done_link < model.TAIL_EE)
                    | (done_link >= model.TAIL_H))
        flags0 = Signal(FLAG_BITS)
        m.d.comb += [out.i.payload.eq(tsu.o.payload),
                     out.i.payload.meta.flags.eq(tsu.o.payload.meta.flags | flags0),
                     out.i.valid.eq(tsu.o.valid & tail_out),
                     tsu.o.ready.eq(out.i.ready | ~tail_out)]
        with m.If(tsu.o.valid & tsu.o.ready):
            m.d.sync += flags0.eq(Mux(tail_out, 0, flags0 | tsu.o.payload.meta.flags))
        m.d.comb += [out.now.eq(now), out.stamp.payload.eq(sq.r_data),
                     out.stamp.valid.eq(sq.r_rdy), sq.r_en.eq(out.stamp.ready)]
        wiring.connect(m, out.result, wiring.flipped(self.result))
