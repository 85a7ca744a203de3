"""The task-space circuits: the paper's yellow blocks, the approximation gate and the sequencer.

control_step.py  TaskSpaceUnit (J, M, both LDL^T, Lambda, the control law, tau as programs on
                 one multiply-accumulate engine) and ControlStep (one whole TS-CTC step,
                 state in, torque out)
step_sequencer.py  the sequencer (the paper's micro-controller)
output.py        OutputStage (clamp, rate limit, gravity-free) and StepResult (the result port)
gate.py          the approximation gate (paper Sec. 4.3)
trajectory.py    the trajectory unit (segment coefficients -> targets at each tick)
Models: golden/fixed/taskspace/ (the same file names; the output stage's is in control_step.py).
"""
