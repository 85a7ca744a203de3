"""Bit-accurate fixed-point model of the Corki-HW accelerator (mirrors hw/ unit by unit).

datapath/   formats.py (the format table, one place), program.py (the statements every
            program unit runs, and their exact arithmetic), symbols.py, sincos.py (CORDIC),
            reciprocal.py
dataflow/   pose.py, velocity.py, acceleration.py, force.py, torque.py, end_effector.py (one per
            RTL unit) and top.py (the whole chain: fixed_constants(robot), quantize_states,
            run_dataflow, to_si)
taskspace/  control_step.py (the task-space chain as programs, the output stage, a whole
            step), gate.py (the approximation gate), trajectory.py (the trajectory unit)
"""
