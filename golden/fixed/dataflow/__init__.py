"""golden/fixed/dataflow: see golden/fixed/__init__.py; RTL: hw/dataflow/."""
