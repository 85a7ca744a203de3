"""python -m hw.export --robot NAME_OR_URDF [--ee-frame F] --out DIR: the command the host
interface issue names (external checks call it). The work is hw/host/export.py's; this is its
entry point at the name users type."""
import sys

from hw.host.export import main

if __name__ == "__main__":
    sys.exit(main())
