"""Stream payload fields (32-bit words) between the dataflow units, in stream order.

Each unit's payload is {meta, these words}; see hw/engine.py for meta. Names match the
registers of golden/fixed/<unit>.py, so a field means the same thing in model and RTL.
"""
from golden.fixed.symbols import flat, mat, vec

RR, R, P = flat(mat("Rr")), flat(mat("R")), vec("p")
SINCOS_IN = ["q", "dq"]                                   # from the sequencer (clamped)
POSE_IN = ["s", "c", "dq"]                                # from the sin/cos unit
POSE_OUT = RR + R + P + ["dq"]                            # -> FIFO 1 -> velocity
VELOCITY_OUT = POSE_OUT + vec("v") + vec("w")             # -> FIFO 2 -> acceleration
ACCELERATION_OUT = RR + R + P + vec("v") + vec("w") + vec("a") + vec("dw")  # -> FIFO 3, EE
FORCE_OUT = RR + vec("f") + vec("m")                      # -> line buffer -> torque
TORQUE_OUT = ["h"]
END_EFFECTOR_OUT = (vec("P") + flat(mat("Ree")) + vec("dxl") + vec("dxa") + vec("dJl")
                    + vec("dJa"))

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
