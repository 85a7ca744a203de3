"""golden/fixed/datapath: see golden/fixed/__init__.py; RTL: hw/datapath/."""
