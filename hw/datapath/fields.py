"""Stream payload fields (32-bit words) between the dataflow units, in stream order.

Each unit's payload is {meta, these words}; see hw/datapath/engine.py for meta. Names match the
registers of golden/fixed/<unit>.py, so a field means the same thing in model and RTL.
A link's relative rotation travels as golden.fixed.dataflow.pose.rotation_words(robot): s, c for an
axis-aligned robot (Panda, UR), the nine entries Rr otherwise; hence `streams(robot)`.
"""
from golden.fixed.dataflow import pose
from hw import registry
from golden.fixed.datapath.symbols import flat, mat, vec

R, P = flat(mat("R")), vec("p")
SINCOS_IN = ["q", "dq"]                                   # from the sequencer (clamped)
POSE_IN = ["s", "c", "dq"]                                # from the sin/cos unit
TORQUE_OUT = ["h"]
END_EFFECTOR_OUT = (vec("P") + flat(mat("Ree")) + vec("dxl") + vec("dxa") + vec("dJl")
                    + vec("dJa"))



def streams(robot) -> dict:
    """{stream name: fields} of every stream between units, for this robot."""
    rot = list(pose.rotation_words(robot))
    pose_out = rot + R + P + ["dq"]                                        # -> FIFO 1 -> velocity
    return {
        "sincos_in": SINCOS_IN, "pose_in": POSE_IN, "pose_out": pose_out,
        "velocity_out": pose_out + vec("v") + vec("w"),                    # -> FIFO 2 -> acc.
        "acceleration_out": (rot + R + P + vec("v") + vec("w") + vec("a") + vec("dw")
                             + vec("L") + vec("Hc")),                  # FIFO 3
        "force_out": rot + vec("f") + vec("m"),                            # -> line buffer
        "torque_out": TORQUE_OUT, "end_effector_out": END_EFFECTOR_OUT,
    }


# (input stream, output stream) of each unit: hw.registry
UNIT_STREAMS = {n: u.streams for n, u in registry.UNITS.items() if u.streams}


def unit_fields(robot, unit) -> tuple:
    """(input fields, output fields) of a unit for this robot."""
    st = streams(robot)
    a, b = UNIT_STREAMS[unit]
    return st[a], st[b]


# meta.mask bits: which consumers an item of the forward pass serves (the no-reuse ablation
# sends one pass per consumer; the normal build one pass with every bit set).
MASK_JACOBIAN = 1 << 0     # keep the link pose in the scratchpad (Jacobian / mass matrix)
MASK_VELOCITY = 1 << 1
MASK_ACCELERATION = 1 << 2
MASK_END_EFFECTOR = 1 << 3
MASK_FORCE = 1 << 4
MASK_ALL = 0b11111
# The baseline without reuse: forward kinematics, Jacobian poses, dJdq (+dx), h each recompute
# their own link pass. (The FK pass stops at the last link pose: its final end-effector
# transform is not charged, which can only flatter the baseline.)
PASSES_NO_REUSE = (0, MASK_JACOBIAN, MASK_VELOCITY | MASK_ACCELERATION | MASK_END_EFFECTOR,
                   MASK_VELOCITY | MASK_ACCELERATION | MASK_FORCE)
PASSES_REUSE = (MASK_ALL,)
