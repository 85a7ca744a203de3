"""The dataflow accelerator (paper Sec. 4.2, blue blocks): one control step in, terms out.

    states -> Sequencer (clamp, issue links) -> SinCos -> PoseUnit =FIFO1=> VelocityUnit
    =FIFO2=> AccelerationUnit -> fork -+=FIFO3=> ForceUnit -> LineBuffer (reverse) -> TorqueUnit
                                       +-> EndEffectorUnit (last link) -> result FIFO
    ResultCollector (hw/dataflow/result.py): h by link + end-effector result + time stamp -> result
    FIFO1, FIFO2: FilterQueue (hw/datapath/filter_queue.py), the items the next unit does not
    need (meta.mask) dropped at its head; FIFO3: a lib.fifo.SyncFIFO behind the fork

Ports:
    states   In  stream {q[n], dq[n]}                       (hw.dataflow.sequencer.states_layout)
    result   Out stream {flags, cycles, p[3], R[9], dx[6], dJdq[6], h[n]}  (result_layout)
    pose_addr In / pose_data Out   scratchpad read port: link poses {R[9], p[3]} kept for the
                                   Jacobian / mass-matrix units, address bank*n + link (bank =
                                   step parity), one cycle read latency
    busy     Out the datapath holds work
    poses_done Out pulse: the step's last link pose is in the scratchpad (readable this cycle)
    ee_valid Out the result's end-effector words (p, R, dx, dJdq) are readable in the payload
             already, before h (they stay until the result is taken)
Formats: golden/fixed/datapath/formats.py. Bit-accurate model:
golden.fixed.dataflow.top.run_dataflow. `cycles` = cycles from the state's acceptance to the result
being valid.

Build options (the paper's ablation): pipelined=False issues one link only when the whole
datapath is idle; reuse=False runs one link pass per consumer (hw.datapath.fields.PASSES_NO_REUSE).
`lanes` = {unit name: (full lanes, constant lanes)} of multiply-accumulate lanes (hw.datapath.mac):
by default hw.datapath.lanes.choose_lanes(robot), chosen per robot within the DSP budget
(hw/datapath/lanes.py); units given in `lanes` override it. `regfiles` = {unit name: "ff" |
"ram" | "ram_by_link" | "auto"}: each unit's register file (hw.datapath.engine.REGFILES), by
default hw.datapath.lanes.choose_regfiles(robot, lanes) (LUT-RAM everywhere, one writer lane
per register wherever no cycle gets later; "auto" in the ablation builds); units given
override it. `sincos_units`: the sin/cos unit, by default ("auto")
hw.datapath.lanes.choose_sincos_units (a SinCosBank of that many iterative CORDICs, or the
pipelined SinCosUnit, whichever keeps every cycle; the pipelined one in the ablation builds);
None: the pipelined unit; a number: a bank of that many.
"""
from amaranth.hdl import Module, Signal, signed
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from golden.fixed.datapath.formats import WORD
from hw.datapath import fields
from hw.dataflow.acceleration import AccelerationUnit
from hw.dataflow.end_effector import EndEffectorUnit
from hw.datapath.filter_queue import FilterQueue
from hw.datapath.engine import AUTO, payload_layout
from hw.dataflow.force import ForceUnit
from hw.datapath.lanes import choose_regfiles, choose_sincos_units, dataflow_lanes
from hw.dataflow.line_buffer import LineBuffer
from hw.dataflow.pose import PoseUnit
from hw.dataflow.result import STAMP_BITS, ResultCollector, result_layout
from hw.dataflow.scratchpad import Scratchpad
from hw.dataflow.sequencer import Sequencer, states_layout
from hw.datapath.sincos import SinCosBank, SinCosUnit
from hw.datapath.stream_fork import StreamFork
from hw.dataflow.torque import TorqueUnit
from hw.dataflow.velocity import VelocityUnit

POSE_WORDS = fields.R + fields.P


class Dataflow(wiring.Component):
    """The dataflow part (module docstring: ports, formats, cycles). consts:
    golden.fixed.dataflow.top.FixedConstants; lanes: {unit: (full, constant)} over the lanes
    hw.datapath.lanes.choose_lanes picks for consts.robot; pipelined / reuse: the ablation switches;
    fifo_depth: the three FIFOs' depth."""

    def __init__(self, consts, lanes=None, pipelined=True, reuse=True, fifo_depth=2,
                 regfiles=None, sincos_units=AUTO):
        self.consts = consts
        self.n = consts.n
        self.lanes = dataflow_lanes(consts.robot, lanes)
        # the pipeline model that chooses the register files knows the pipelined, reusing
        # build only; the ablation builds take each unit's own choice (never a later item)
        modelled = pipelined and reuse
        chosen = (choose_regfiles(consts.robot, self.lanes) if modelled
                  else dict.fromkeys(self.lanes, AUTO))
        self.regfiles = {**chosen, **(regfiles or {})}
        if sincos_units == AUTO:
            sincos_units = (choose_sincos_units(consts.robot, self.lanes, self.regfiles)
                            if modelled else None)
        self.sincos_units = sincos_units
        self.pipelined = pipelined
        self.reuse = reuse
        self.fifo_depth = fifo_depth
        super().__init__({
            "states": In(stream.Signature(states_layout(self.n))),
            "result": Out(stream.Signature(result_layout(self.n))),
            "pose_addr": In(range(2 * self.n)),
            "pose_data": Out(data.ArrayLayout(signed(WORD), len(POSE_WORDS))),
            "busy": Out(1),
            "poses_done": Out(1),
            "ee_valid": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        n, robot, L = self.n, self.consts.robot, self.lanes
        passes = fields.PASSES_REUSE if self.reuse else fields.PASSES_NO_REUSE
        m.submodules.seq = seq = Sequencer(self.consts, passes, self.pipelined)
        m.submodules.sincos = sincos = (SinCosUnit() if self.sincos_units is None
                                        else SinCosBank(self.sincos_units))
        F = self.regfiles
        m.submodules.pose = pose = PoseUnit(robot, L["pose"], self.pipelined, F["pose"])
        m.submodules.velocity = vel = VelocityUnit(robot, L["velocity"], self.pipelined,
                                                   F["velocity"])
        m.submodules.acceleration = acc = AccelerationUnit(robot, L["acceleration"],
                                                           self.pipelined, F["acceleration"])
        m.submodules.force = frc = ForceUnit(robot, L["force"], self.pipelined, F["force"])
        m.submodules.torque = trq = TorqueUnit(robot, L["torque"], self.pipelined, F["torque"])
        m.submodules.end_effector = ee = EndEffectorUnit(robot, L["end_effector"],
                                                         self.pipelined, F["end_effector"])
        st = fields.streams(robot)
        m.submodules.line_buffer = lb = LineBuffer(n, st["force_out"])
        m.submodules.fork = fork = StreamFork(payload_layout(st["acceleration_out"]))
        d = self.fifo_depth
        m.submodules.fifo1 = f1 = FilterQueue(pose.o.payload.shape(), depth=d)
        m.submodules.fifo2 = f2 = FilterQueue(vel.o.payload.shape(), depth=d)
        m.submodules.fifo3 = f3 = fifo.SyncFIFO(width=len(acc.o.payload.as_value()), depth=d)
        m.submodules.ee_fifo = fe = fifo.SyncFIFO(width=len(ee.o.payload.as_value()), depth=2)
        m.submodules.stamps = ts = fifo.SyncFIFO(width=STAMP_BITS, depth=4)

        # Cycle counter and time stamps of accepted states.
        now = Signal(STAMP_BITS)
        m.d.sync += now.eq(now + 1)
        wiring.connect(m, wiring.flipped(self.states), seq.states)
        m.d.comb += [seq.can_accept.eq(ts.w_rdy), ts.w_en.eq(seq.accepted), ts.w_data.eq(now)]

        wiring.connect(m, seq.links, sincos.i)
        wiring.connect(m, sincos.o, pose.i)

        # src => filter queue => dst: the items without dst's bit in meta.mask are dropped
        for src, queue, dst, bit in ((pose, f1, vel, fields.MASK_VELOCITY),
                                     (vel, f2, acc, fields.MASK_ACCELERATION)):
            wiring.connect(m, src.o, queue.i)
            wiring.connect(m, queue.o, dst.i)
            m.d.comb += queue.keep.eq((queue.o.payload.meta.mask & bit) != 0)

        # Fork: every item with FORCE to FIFO3; the last link with END_EFFECTOR to that unit.
        wiring.connect(m, acc.o, fork.i)
        meta = acc.o.payload.meta
        m.d.comb += [fork.need_a.eq((meta.mask & fields.MASK_FORCE) != 0),
                     fork.need_b.eq(((meta.mask & fields.MASK_END_EFFECTOR) != 0)
                                    & (meta.link == n - 1))]
        m.d.comb += [f3.w_data.eq(fork.a.payload.as_value()), f3.w_en.eq(fork.a.valid),
                     fork.a.ready.eq(f3.w_rdy),
                     frc.i.payload.as_value().eq(f3.r_data), frc.i.valid.eq(f3.r_rdy),
                     f3.r_en.eq(frc.i.ready)]
        wiring.connect(m, fork.b, ee.i)
        wiring.connect(m, frc.o, lb.i)
        wiring.connect(m, lb.o, trq.i)

        # Scratchpad: link poses for the Jacobian / mass-matrix units (two banks by step).
        m.submodules.scratchpad = sp = Scratchpad(n, len(POSE_WORDS), WORD)
        pose_taken = pose.o.valid & pose.o.ready
        m.d.comb += [sp.write.eq(pose_taken
                                 & ((pose.o.payload.meta.mask & fields.MASK_JACOBIAN) != 0)),
                     sp.link.eq(pose.o.payload.meta.link),
                     self.poses_done.eq(sp.done), sp.addr.eq(self.pose_addr),
                     self.pose_data.eq(sp.data)]
        for k, f in enumerate(POSE_WORDS):
            m.d.comb += sp.pose[k].eq(getattr(pose.o.payload, f))

        # End-effector results queue and time stamps -> result collector (h by link).
        m.d.comb += [fe.w_data.eq(ee.o.payload.as_value()), fe.w_en.eq(ee.o.valid),
                     ee.o.ready.eq(fe.w_rdy), self.ee_valid.eq(fe.r_rdy)]
        m.submodules.result = res = ResultCollector(n)
        wiring.connect(m, trq.o, res.h)
        for queue, port in ((fe, res.ee), (ts, res.stamp)):     # FIFO words -> payloads
            m.d.comb += [port.payload.eq(queue.r_data), port.valid.eq(queue.r_rdy),
                         queue.r_en.eq(port.ready)]
        m.d.comb += res.now.eq(now)
        wiring.connect(m, res.result, wiring.flipped(self.result))

        busy = (sincos.busy | pose.busy | vel.busy | acc.busy | frc.busy | trq.busy | ee.busy
                | lb.busy | f1.busy | f2.busy | f3.r_rdy)
        m.d.comb += [seq.idle.eq(~busy), self.busy.eq(busy | seq.links.valid)]
        return m
