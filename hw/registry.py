"""Every unit of the accelerator, named once: its block in the paper's figure, its RTL class,
its bit-accurate model, its streams and its reference lanes. hw/, sim/ and tests/ read the
unit lists from here (nothing else spells them out).

    block "dataflow"   the blue blocks (paper Sec. 4.2), link by link: hw/dataflow/ (top.py
                       joins them)
    block "taskspace"  the yellow blocks, the gate and the sequencer: hw/taskspace/
                       (control_step.py, gate.py, trajectory.py)
    block "datapath"   shared arithmetic used inside the others: hw/datapath/ (CORDIC sin/cos,
                       pipelined and iterative, are the units listed here; the engine, lanes
                       and reciprocal are parts)
Models: golden/fixed/ in the same folders, the same file names.

Lanes: (full, constant) multiply-accumulate lanes (hw/datapath/mac.py): a full 32-bit lane is
4 DSP48E1, a constant one 2 (golden.numerics.dsp_cost); the task-space unit's 48-bit lanes 6
and 3, plus 4 for its one reciprocal lane (hw/datapath/reciprocal.py): the dataflow reference
totals 60 DSP48E1, and a whole step gives its end-effector unit one constant lane more (2,
hw.datapath.lanes.step_lanes); the task space's 7 x 6 + 3 x 3 + 4 = 55, the gate's multiplier 1
(hw/taskspace/gate.py), the trajectory unit 4: 122, the paper's 122.

How lanes are chosen: hw/datapath/lanes.py, the one place. The dataflow units' lanes here are
the Panda's hand-tuned reference design (docs/RESULTS.md), 60 DSP48E1: their cost is the
dataflow part's DSP budget (hw.datapath.lanes.BUDGET_DSP) and they are one of the chooser's
starting points, but hw.dataflow.top.Dataflow builds with hw.datapath.lanes.choose_lanes(robot)
(per robot, from its programs, within that budget; for the Panda it returns these very lanes)
unless given lanes=. The task-space unit's lanes here are its default
(hw/taskspace/control_step.py) for every arm: with the shorter chain its poses-time programs
are lane-bound, and 7 + 3 is what the DSP budget leaves (hw.datapath.lanes.
choose_taskspace_lanes is a per-robot proposal that is not wired in).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class UnitEntry:
    """One unit: name, block, RTL class ("module:Class"), model module, (input stream,
    output stream) names of hw.datapath.fields.streams (None for the task-space unit, whose payload
    is
    golden.fixed.taskspace.control_step.input_formats), reference lanes (None: no MAC lanes; module
    docstring: how lanes are chosen)."""
    name: str
    block: str
    rtl: str
    model: str
    streams: tuple | None
    lanes: tuple | None

    def rtl_class(self):
        """The Amaranth component class (imported on demand)."""
        module, cls = self.rtl.split(":")
        return getattr(importlib.import_module(module), cls)


UNITS = {u.name: u for u in (
    UnitEntry("sincos", "datapath", "hw.datapath.sincos:SinCosUnit",
              "golden.fixed.datapath.sincos", ("sincos_in", "pose_in"), None),
    # the same CORDIC folded onto one stage, one angle at a time (the trajectory unit's)
    UnitEntry("sincos_iterative", "datapath", "hw.datapath.sincos:IterativeSinCosUnit",
              "golden.fixed.datapath.sincos", ("sincos_in", "pose_in"), None),
    UnitEntry("pose", "dataflow", "hw.dataflow.pose:PoseUnit",
              "golden.fixed.dataflow.pose", ("pose_in", "pose_out"), (2, 1)),
    UnitEntry("velocity", "dataflow", "hw.dataflow.velocity:VelocityUnit",
              "golden.fixed.dataflow.velocity", ("pose_out", "velocity_out"), (1, 1)),
    UnitEntry("acceleration", "dataflow", "hw.dataflow.acceleration:AccelerationUnit",
              "golden.fixed.dataflow.acceleration", ("velocity_out", "acceleration_out"), (2, 2)),
    UnitEntry("force", "dataflow", "hw.dataflow.force:ForceUnit",
              "golden.fixed.dataflow.force", ("acceleration_out", "force_out"), (4, 0)),
    UnitEntry("torque", "dataflow", "hw.dataflow.torque:TorqueUnit",
              "golden.fixed.dataflow.torque", ("force_out", "torque_out"), (3, 0)),
    UnitEntry("end_effector", "dataflow", "hw.dataflow.end_effector:EndEffectorUnit",
              "golden.fixed.dataflow.end_effector", ("acceleration_out", "end_effector_out"),
              (1, 0)),
    UnitEntry("taskspace", "taskspace", "hw.taskspace.control_step:TaskSpaceUnit",
              "golden.fixed.taskspace.control_step", None, (7, 3)),
    UnitEntry("gate", "taskspace", "hw.taskspace.gate:GateUnit",
              "golden.fixed.taskspace.gate", None, None),
    UnitEntry("trajectory", "taskspace", "hw.taskspace.trajectory:TrajectoryUnit",
              "golden.fixed.taskspace.trajectory", None, (1, 0)),
)}


def names(*blocks) -> tuple:
    """Unit names of the given blocks (all if none), in pipeline order."""
    return tuple(n for n, u in UNITS.items() if not blocks or u.block in blocks)


def reference_lanes(*blocks) -> dict:
    """{unit: reference lanes} of the units with MAC lanes in the given blocks (module
    docstring: what they are; the lanes a build uses come from hw/datapath/lanes.py)."""
    return {n: UNITS[n].lanes for n in names(*blocks) if UNITS[n].lanes is not None}
