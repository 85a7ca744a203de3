"""Bit-accurate fixed-point model of the Corki-HW accelerator (mirrors hw/ unit by unit).

formats.py    the format table (one place)
program.py    the MAC-engine arithmetic every dataflow unit uses (statements -> microcode)
sincos.py     CORDIC sin/cos unit
pose.py, velocity.py, acceleration.py, force.py, torque.py, end_effector.py: one per RTL unit
dataflow.py   the whole chain: fixed_constants(robot), quantize_states, run_dataflow, to_si
"""
