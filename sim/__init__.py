"""cocotb testbenches and runners for the Corki-HW RTL (see sim/run.py)."""
