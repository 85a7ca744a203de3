"""golden/fixed/taskspace: see golden/fixed/__init__.py; RTL: hw/taskspace/."""
