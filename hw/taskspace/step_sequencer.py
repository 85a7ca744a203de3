"""The whole step's sequencing of ControlStep (hw/taskspace/control_step.py), on its own.

ControlStep keeps the data (the words of each task-space item, the targets queue, the held
trajectory targets, the stamps); this unit holds only the control that orders a step's work:
admission, the gather of the link poses, the task-space items and the end of the step. Its
ports are narrow (no word of data) so that it can be proved on its own (sim/formal.py,
step_seq*).
"""
from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.taskspace import control_step as model
from golden.fixed.taskspace import gate as gate_model


def item_layout(programs):
    """One task-space item's control: link (the program, the unit's meta.link) and last (the
    tail item that takes the dataflow's result: it carries h and ends the step)."""
    return data.StructLayout({"link": range(programs), "last": 1})


class SequencerState:
    """StepSequencer's control registers, made in its constructor so that a proof can see
    them (sim/formal.py's k-induction ties its reference model to them); not ports, and
    driven only by StepSequencer.elaborate. Each is described where elaborate uses it."""

    def __init__(self, n, segments, groups, laws):
        self.waiting, self.bank, self.pending, self.reading = (
            Signal(name=x) for x in ("waiting", "bank", "pending", "reading"))
        self.link, self.got = Signal(range(n + 1), name="link"), Signal(range(n + 1), name="got")
        self.item0, self.item1_due, self.whole, self.ee_done = (
            Signal(name=x) for x in ("item0", "item1_due", "whole", "ee_done"))
        self.segments = Signal(segments, name="segments")
        self.step_decision = Signal(groups, name="step_decision")
        self.step_law = Signal(range(laws), name="step_law")
        self.use_traj, self.have_traj = Signal(name="use_traj"), Signal(name="have_traj")


class StepSequencer(wiring.Component):
    """Sequencing of one whole TS-CTC step (ControlStep's "Flow").

    Parameters: n joints; the program indices of the task-space unit (defaults: golden.fixed.
    taskspace.control_step): segments (SEGMENTS, program 1 + k is segment k), groups (the
    gate's GROUP_NAMES, each a segment's name), full (FULL), tail / tail_ee / tail_h (TAIL,
    TAIL_EE, TAIL_H: + law), laws (len(LAWS)).

    Ports:
        steps_valid  In   a step is offered (ControlStep.steps.valid)
        from_traj    In   its targets come from the trajectory unit (sampled at acceptance)
        room         In   every unit a step enters can take it (the dataflow's states, the
                          targets and stamp FIFOs, the gate's q)
        tick_ready   In   the trajectory unit takes a tick
        steps_ready  Out  a step is accepted if offered (room, no step in the dataflow part,
                          and the tick taken if it needs one)
        accept       Out  steps_valid & steps_ready: the step enters the dataflow part, the
                          targets FIFO and the gate this cycle
        tick_valid   Out  offer the step's tick to the trajectory unit
        targets_valid In / targets_ready Out   the trajectory unit's targets (ControlStep
                          latches them when both are high; held until the step ends)
        use_traj     Out  the step in flight takes its targets from the trajectory unit
        poses_done   In   pulse: the step's link poses are in the scratchpad
        banks_free   In   the task-space unit issues no item (its link banks, which the
                          gather writes, are not being read: the last step's tail may still
                          run when this step's poses are done); the gather waits for it
        pose_addr    Out  scratchpad read address bank n + link (1-cycle read)
        gather       Out  latch pose_data into link gather_link's pose registers this cycle
        gather_link  Out  the link being latched
        decision     In   stream unsigned(len(groups)): the gate's decision for the step
        law          In   the control law (sampled at the step's first item, for its tail)
        item         Out  stream item_layout: the task-space unit's next item (meta.link,
                          and last: the tail item that takes the dataflow's result)
        ee_valid     In   the dataflow's end-effector words are readable (until its result
                          is taken)
        result_valid In   the dataflow's result is valid; result_ready Out: it is taken (and
                          with it the targets FIFO read, the stamp FIFO written: the step ends)
        updated      Out  the step's decision (for the stamp; valid once its first item is
                          taken)
        busy         Out  a step is in the sequencer, or trajectory targets are held
    States: idle -> waiting (accepted, in the dataflow part) -> pending (poses_done seen) ->
    reading (links 0 .. n-1 of the step's bank, one per cycle) -> item0 (the first item due:
    FULL if the decision updates every group, else "always") -> segments (a gated step's
    updated groups' segments and "post", lowest first, one item each) -> item1_due (the
    tail: a FULL step's TAIL + law once result_valid; a gated step's TAIL_EE + law once
    ee_valid, then TAIL_H + law once result_valid; each tail item also waits for trajectory
    targets when use_traj) -> idle, the bank flipped. Bound: the gather starts 2 cycles after
    poses_done (with banks_free high; later by as long as it is low) and latches one link
    a cycle; no item is offered from its start to its end; every item is offered in the
    cycle after the previous one is taken, or as soon as what it waits for (decision,
    ee_valid, result_valid, targets) arrives. So, when poses_done, the decision, ee_valid &
    the targets and result_valid come within P, D, E, R cycles of the acceptance, item.ready
    is low at most s cycles in a row and banks_free at most B, a step ends (its result
    taken) within max(A + I (s + 1), E + 2 (s + 1), R + s + 1) - 1 cycles of its
    acceptance, where A = max(P + B + n + 2, D) is when its first item can be offered and
    I = len(segments) + 1 the most items a step issues (a gated step updating all groups but
    one; one updating all runs FULL and its tail, 2 items); the bound is reached (proved
    tight by sim/formal.py step_seq, step_seq_n3). One step at a time: a step is accepted
    only while none is in flight (at the result's cycle at the earliest).
    """

    def __init__(self, n, segments=model.SEGMENTS, groups=gate_model.GROUP_NAMES,
                 full=model.FULL, tail=model.TAIL, tail_ee=model.TAIL_EE, tail_h=model.TAIL_H,
                 laws=len(model.LAWS)):
        self.n = n
        self.segments = tuple(segments)
        self.groups = tuple(groups)
        self.full, self.tail, self.tail_ee, self.tail_h = full, tail, tail_ee, tail_h
        self.laws = laws
        self.programs = tail_h + laws               # programs FULL .. TAIL_H + last law
        super().__init__({
            "steps_valid": In(1), "from_traj": In(1), "room": In(1), "tick_ready": In(1),
            "steps_ready": Out(1), "accept": Out(1), "tick_valid": Out(1),
            "targets_valid": In(1), "targets_ready": Out(1), "use_traj": Out(1),
            "poses_done": In(1), "banks_free": In(1), "pose_addr": Out(range(2 * n)),
            "gather": Out(1), "gather_link": Out(range(n + 1)),
            "decision": In(stream.Signature(unsigned(len(self.groups)))),
            "law": In(range(laws)),
            "item": Out(stream.Signature(item_layout(self.programs))),
            "ee_valid": In(1), "result_valid": In(1), "result_ready": Out(1),
            "updated": Out(len(self.groups)),
            "busy": Out(1),
        })
        self.state = SequencerState(n, len(self.segments), len(self.groups), laws)

    def elaborate(self, platform):
        m = Module()
        n = self.n
        S = len(self.segments)

        # Admission: at most one step waits for its poses (scratchpad banks) at a time.
        st = self.state
        waiting = st.waiting                # a step is in the dataflow part, not yet gathered
        room = self.room & ~waiting
        # (the trajectory unit's tick.ready follows its valid: offer the tick on `room`)
        ok = room & (~self.from_traj | self.tick_ready)
        accepted = self.steps_valid & ok
        m.d.comb += [self.steps_ready.eq(ok), self.accept.eq(accepted),
                     self.tick_valid.eq(self.steps_valid & room & self.from_traj)]

        # Gather: as soon as the step's link poses are in the scratchpad (poses_done), read
        # links 0 .. n-1 of its bank (one per cycle, 1-cycle read) for program 0.
        bank = st.bank
        pending = st.pending                # poses_done seen, gather not started
        reading = st.reading
        link, got = st.link, st.got
        item0 = st.item0                    # poses gathered: the step's first item is due
        segments = st.segments              # programs 1 + k still to run (bit k)
        item1_due = st.item1_due            # every poses-time item accepted: the tail is next
        whole = st.whole                    # ... in one item (a FULL step), else split at h
        ee_done = st.ee_done                # the split tail's part before h is accepted
        step_decision = st.step_decision    # the gate's, for the stamp
        step_law = st.step_law              # the law, sampled at the step's first item
        m.d.comb += [self.pose_addr.eq(bank * n + link), self.gather.eq(reading),
                     self.gather_link.eq(got), self.updated.eq(step_decision)]
        use_traj = st.use_traj              # this step's targets come from the trajectory unit
        have_traj = st.have_traj            # ... and they are held (ControlStep's `held`)
        m.d.comb += [self.targets_ready.eq(~have_traj), self.use_traj.eq(use_traj)]
        with m.If(self.targets_valid & self.targets_ready):
            m.d.sync += have_traj.eq(1)
        with m.If(accepted):                # (only while ~waiting: one step in the dataflow)
            m.d.sync += [waiting.eq(1), use_traj.eq(self.from_traj)]
        with m.If(self.poses_done):
            m.d.sync += pending.eq(1)
        with m.If(pending & ~reading & self.banks_free):
            m.d.sync += [pending.eq(0), reading.eq(1), link.eq(1), got.eq(0)]
        with m.If(reading):
            m.d.sync += [got.eq(got + 1), link.eq(link + 1)]
            with m.If(got == n - 1):
                m.d.sync += [reading.eq(0), item0.eq(1), link.eq(0)]

        # Items: the gate's decision picks FULL (every group) or "always", the updated groups'
        # segments and "post" (golden.fixed.taskspace.control_step.step_programs); then the
        # law's tail.
        decision = self.decision.payload
        first_seg = Signal(S)
        seg = {name: k for k, name in enumerate(self.segments)}
        base = self.full + 1                # program of segment 0
        m.d.comb += first_seg.eq((1 << seg["post"]) | sum(
            decision[g] << seg[name] for g, name in enumerate(self.groups)))
        full = decision == (1 << len(self.groups)) - 1
        next_seg = Signal(range(S))
        for k in reversed(range(S)):        # the lowest pending segment
            with m.If(segments[k]):
                m.d.comb += next_seg.eq(k)
        first = item0 & self.decision.valid
        # The tail, which takes the step's targets (so they may come from the trajectory unit
        # after the poses): a FULL step's in one item once the dataflow's result is valid; a
        # gated step's part before h as soon as the end-effector words are (ee_valid), the
        # rest with h.
        targets_in = ~use_traj | have_traj
        item_ee = item1_due & ~whole & ~ee_done & self.ee_valid & targets_in
        item1 = item1_due & (whole | ee_done) & self.result_valid & targets_in
        tail = Mux(item_ee, self.tail_ee, Mux(whole, self.tail, self.tail_h)) + step_law
        m.d.comb += [self.item.payload.link.eq(
                         Mux(first, Mux(full, self.full, base + seg["always"]),
                             Mux(segments.any(), base + next_seg, tail))),
                     self.item.payload.last.eq(item1),
                     self.item.valid.eq(first | segments.any() | item_ee | item1)]
        taken = self.item.valid & self.item.ready
        with m.If(taken & first):
            m.d.comb += self.decision.ready.eq(1)
            m.d.sync += [item0.eq(0), segments.eq(Mux(full, 0, first_seg)),
                         item1_due.eq(full), whole.eq(full), step_decision.eq(decision),
                         step_law.eq(self.law)]
        with m.If(taken & ~first & segments.any()):
            rest = segments & ~(1 << next_seg)
            m.d.sync += [segments.eq(rest), item1_due.eq(~rest.any())]
        with m.If(taken & item_ee):
            m.d.sync += ee_done.eq(1)
        with m.If(taken & item1):
            m.d.comb += self.result_ready.eq(1)
            m.d.sync += [item1_due.eq(0), ee_done.eq(0), bank.eq(~bank), waiting.eq(0)]
            with m.If(use_traj):
                m.d.sync += have_traj.eq(0)
        m.d.comb += self.busy.eq(waiting | pending | reading | item0 | segments.any()
                                 | item1_due | have_traj)
        return m
