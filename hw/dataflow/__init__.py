"""The dataflow accelerator: the paper's blue blocks (Sec. 4.2), link by link.

sequencer.py   clamps a state and issues its links to the CORDIC sin/cos unit
pose.py, velocity.py, acceleration.py, force.py, torque.py, end_effector.py: one program unit
               each (hw.datapath.engine), joined by lib.stream FIFOs
line_buffer.py reverses the links between the forward and backward passes
top.py         Dataflow: the units joined, {q, dq} in, {p, R, dx, dJdq, h} out
Models: golden/fixed/dataflow/ (the same file names).
"""
