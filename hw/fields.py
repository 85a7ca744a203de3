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
