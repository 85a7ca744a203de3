"""cocotb testbench: the closed loop with the RTL as the controller (sim/closed_loop.py).

The whole accelerator (Verilog top corki_axi) drives the MuJoCo plant (sim/plant.py) inside
this process: each control tick the plant's (q, dq) go through the host driver
(hw/host/driver.py Corki, cocotbext-axi backend) as a trajectory-mode frame, the result
frame's tau moves the plant. The bus models are sim/tb_axi.py's (pauses CORKI_PAUSE,
seeded by CORKI_SEED).

    CORKI_VECTORS  npz: the sim.closed_loop.Episode's fields (NaN for None)
    CORKI_OUT      npz written with the episode's arrays (sim.closed_loop.run_episode)
"""
import os

import cocotb
import numpy as np


@cocotb.test()
async def episode(dut):
    """One closed-loop episode through the bus; every step's result frame decoded."""
    from golden.robot import load_robot
    from hw.host.driver import Corki
    from sim.axi_backend import CocotbBackend
    from sim.closed_loop import DriverController, episode_from_vectors, run_episode
    from sim.tb_axi import setup
    vec, _, master, source, sink = await setup(dut)
    ep = episode_from_vectors(vec)
    robot = load_robot(ep.robot, ep.ee_frame)
    ctrl = DriverController(Corki(robot, CocotbBackend(master, source, sink)), ep)
    await ctrl.configure()
    res = await run_episode(ep, robot, ctrl)
    np.savez(os.environ["CORKI_OUT"], **res)
