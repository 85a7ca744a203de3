"""The paper's published figures that models here are built on or compared with (Corki, ISCA
2025; SPEC section 7): written once, here."""

FRAME_MS = 249.4                 # RoboFlamingo baseline, ms per frame (Sec. 2.2)
LLM_SHARE, CONTROL_SHARE, COMM_SHARE = 0.727, 0.099, 0.174
LLM_MS = FRAME_MS * LLM_SHARE    # inference per frame (per inference for Corki)
CONTROL_MS = FRAME_MS * CONTROL_SHARE
COMM_MS = FRAME_MS * COMM_SHARE
FRAME_RATE = 30.0                # Hz: the policy's frame rate
CONTROL_SPEEDUP = 29.0           # the accelerator vs the robot's CPU, "up to" (Sec. 6.3)
SPEEDUPS = {"Corki-1": 1.2, "Corki-9": 9.1, "Corki-ADAP": 5.9}   # end to end (Sec. 6.3)
SW_SLOWDOWN = 0.436              # Corki-SW's latency above Corki-5's (Sec. 6.3)
SW_HZ, CORKI5_HZ = 18.7, 26.9
ENERGY_RATIO = 9.2               # Corki-9's energy below the baseline's (Sec. 6.3)
LONG_TAIL_BASELINE_LOWER = 0.560  # the baseline's relative frame-latency variation below
                                  # Corki's (Sec. 6.3, sorted latencies; the measure undefined)
