"""The shared datapath the blue and yellow blocks are built from.

engine.py       a program unit: statements (golden.fixed.datapath.program) -> microcode ROMs
                and lanes; schedule.py the pure-Python list scheduler behind it; lanes.py how
                each unit's lanes are chosen per robot
mac.py          the multiply-accumulate lane; reciprocal.py the reciprocal lane
sincos.py       the CORDIC sin/cos unit
fields.py       the stream payload fields between units; stream_fork.py, unit_wrapper.py:
                stream helpers
"""
