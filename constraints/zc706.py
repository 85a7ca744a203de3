"""ZC706 (XC7Z045-2FFG900) platform for Amaranth, modelled on amaranth_boards/kc705.py.

amaranth-boards 0.0.21 has no ZC706, so the project defines it. Only the 200 MHz system clock
(SYSCLK, LVDS pair H9 / G9, SPEC §6) is declared: the accelerator talks to the Zynq PS over
AXI (added with the host interface), not to board I/O. Building needs Vivado on PATH
(`make bitstream`); without it hw/synth.py gives the open-source estimate.
"""
from amaranth.build import Attrs, Clock, DiffPairs, Resource
from amaranth.vendor import XilinxPlatform

__all__ = ["ZC706Platform"]


class ZC706Platform(XilinxPlatform):
    device = "xc7z045"
    package = "ffg900"
    speed = "2"
    default_clk = "sysclk"
    resources = [
        Resource("sysclk", 0, DiffPairs("H9", "G9", dir="i"), Clock(200e6),
                 Attrs(IOSTANDARD="LVDS")),
    ]
    connectors = []
