"""The host side of the accelerator (the Zynq PS's view): registers, buses, export, board flow.

registers.py   the register map, one definition (docs/REGISTERS.md and the C header are
               generated from it)
axi_lite.py    the AXI4-Lite slave that serves it
frames.py      AXI4-Stream state frames in, result frames out (format in docs/REGISTERS.md)
top.py         CorkiAxi: ControlStep behind the registers and the streams
export.py      python -m hw.export: the Verilog top `corki_axi` and the C header
vivado.py      the ZC706 board flow (Vivado build tree: Verilog, XDC, TCL)
driver.py      the host driver (one class; board and simulation backends)
"""
