"""The ZC706 board flow: a Vivado build tree for the accelerator behind the Zynq PS.

    python -m hw.host.vivado --verilog TOP.v --top corki_axi --out DIR [--clock-mhz F] [--run]
                             [--pin PORT=RESOURCE:NUMBER[:SUBSIGNAL][,...]] [--xdc EXTRA.xdc]

writes under DIR

    TOP.v          the given Verilog (copied)
    TOP_bd.v       a wrapper with Vivado's interface attributes (AXI4-Lite slave s_axil, AXI4-Stream
                   slave s_axis and master m_axis, clock aclk, active-low reset aresetn), so that
                   IP integrator infers the interfaces of the module reference exactly
    TOP.xdc        the fabric clock constraint (FCLK_CLK0 at --clock-mhz) and the LOC / IOSTANDARD
                   of every board pin the top uses (--pin, from constraints/zc706.py)
    build.tcl      project for xc7z045ffg900-2; block design: processing_system7 (the ZC706
                   board files' preset if installed, else the IP's own ZC706 preset; the script
                   stops if neither exists rather than guess the PS's DDR and MIO settings),
                   M_AXI_GP0 -> SmartConnect -> s_axil and the AXI DMA's register port, AXI DMA
                   MM2S -> s_axis, m_axis -> S2MM, DMA memory ports -> SmartConnect -> S_AXI_HP0,
                   FCLK_CLK0 = aclk, proc_sys_reset's peripheral_aresetn = aresetn, DMA interrupts
                   (and the top's `irq`, if any) -> IRQ_F2P, address assignment; then synthesis,
                   implementation, bitstream, reports and write_hw_platform -fixed -include_bit
    run.sh         cd DIR; vivado -mode batch -source build.tcl
    README.txt     what to run and where the products appear

and, with --run and `vivado` on PATH, runs it: DIR/TOP.bit and DIR/TOP.xsa (the hand-off for
PetaLinux or a bare-metal BSP), DIR/address_map.txt, DIR/reports/. Without Vivado it prints what
to run on a machine that has it and exits 0. The top's port list is read from the Verilog; a top
without one of the accelerator's ports (REQUIRED_PORTS), or with one of another direction or
width, is refused with a one-line error (exit 1). An output `irq` (or `interrupt`) goes to
IRQ_F2P; other extra ports are put on board pins with --pin, or else left open (outputs) / tied
to 0 by the block design (inputs), with a warning.

Through Amaranth's machinery: `build_plan()` returns an `amaranth.build.run.BuildPlan` (script
`run`), so `build_plan(...).execute_local(DIR)` (or `build()`) runs the flow and returns
`LocalBuildProducts` that `ZC706Platform().toolchain_program(products, TOP)` loads over JTAG; the part name and the
board pins come from `constraints.zc706.ZC706Platform`. PL-only Amaranth designs need none of
this: `ZC706Platform().build(design)` is the stock XilinxPlatform flow.

The TCL was written for Vivado 2023.2 (VIVADO_VERSION) and has not been run here (no Vivado on
this machine). It takes each IP's newest version from the installed catalog, so other releases
should work; `assign_bd_address -target_address_space` needs 2020.1 or newer.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

VIVADO_VERSION = "2023.2"
BD_NAME = "system"            # block design; make_wrapper: top system_wrapper, instance system_i
PS_CELL = "ps7"               # processing_system7 cell name (the XDC names its FCLK pin)
CORE_CELL = "corki_0"         # the accelerator's cell in the block design
ACCEL_BASE = 0x43C0_0000      # AXI4-Lite registers in M_AXI_GP0's space (12-bit address: 4 KiB)
ACCEL_RANGE = "4K"
DMA_BASE = 0x4040_0000        # AXI DMA register block
DMA_RANGE = "64K"
DMA_LENGTH_BITS = 23          # AXI DMA buffer length register width: transfers up to 8 MiB - 1
IRQ_NAMES = ("irq", "interrupt")

# name -> (direction, width): the accelerator's ports, checked in the given Verilog.
REQUIRED_PORTS = {
    "aclk": ("input", 1), "aresetn": ("input", 1),
    "s_axil_awaddr": ("input", 12), "s_axil_awprot": ("input", 3),
    "s_axil_awvalid": ("input", 1), "s_axil_awready": ("output", 1),
    "s_axil_wdata": ("input", 32), "s_axil_wstrb": ("input", 4),
    "s_axil_wvalid": ("input", 1), "s_axil_wready": ("output", 1),
    "s_axil_bresp": ("output", 2), "s_axil_bvalid": ("output", 1), "s_axil_bready": ("input", 1),
    "s_axil_araddr": ("input", 12), "s_axil_arprot": ("input", 3),
    "s_axil_arvalid": ("input", 1), "s_axil_arready": ("output", 1),
    "s_axil_rdata": ("output", 32), "s_axil_rresp": ("output", 2),
    "s_axil_rvalid": ("output", 1), "s_axil_rready": ("input", 1),
    "s_axis_tdata": ("input", 32), "s_axis_tvalid": ("input", 1),
    "s_axis_tready": ("output", 1), "s_axis_tlast": ("input", 1),
    "m_axis_tdata": ("output", 32), "m_axis_tvalid": ("output", 1),
    "m_axis_tready": ("input", 1), "m_axis_tlast": ("output", 1),
}


class FlowError(Exception):
    """A refusal with a one-line reason (the CLI prints it and exits 1)."""


@dataclass(frozen=True)
class Port:
    direction: str          # input / output / inout
    width: int | None       # None: a range that is not two integer literals


# ------------------------------------------------------------------------------------------------
# The top's port list

def _strip_verilog(text):
    """Comments and (* attributes *) removed; strings kept (they hold no port declarations)."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    text = re.sub(r"\(\*.*?\*\)", " ", text, flags=re.S)
    return text


def _width(rng):
    if rng is None:
        return 1
    m = re.fullmatch(r"\[\s*(\d+)\s*:\s*(\d+)\s*\]", rng)
    return abs(int(m[1]) - int(m[2])) + 1 if m else None


_DECL = re.compile(
    r"\b(input|output|inout)\b((?:\s+(?:wire|reg|logic|signed|unsigned|var))*)\s*"
    r"(\[[^\]]*\])?\s*([A-Za-z_][A-Za-z0-9_$]*(?:\s*,\s*[A-Za-z_][A-Za-z0-9_$]*)*)")


def parse_ports(verilog, top):
    """{name: Port} of module `top` in `verilog` (non-ANSI, as Yosys writes it, or ANSI), in
    header order. FlowError if the module is not there."""
    text = _strip_verilog(verilog)
    m = re.search(r"(?<![\\\w$])module\s+" + re.escape(top) + r"\s*(?=[#(;])", text)
    if m is None:
        raise FlowError(f"no module `{top}` in the given Verilog")
    end = text.find("endmodule", m.end())
    body = text[m.end(): end if end >= 0 else len(text)]
    i = 0
    if body.startswith("#"):                                 # skip a parameter list #( ... )
        i = body.index("(")
        depth = 0
        for j in range(i, len(body)):
            depth += {"(": 1, ")": -1}.get(body[j], 0)
            if depth == 0:
                i = j + 1
                break
    rest = body[i:].lstrip()
    header = ""
    if rest.startswith("("):
        depth = 0
        for j, ch in enumerate(rest):
            depth += {"(": 1, ")": -1}.get(ch, 0)
            if depth == 0:
                header, rest = rest[1:j], rest[j + 1:]
                break
    ports = {}
    if re.search(r"\b(input|output|inout)\b", header):      # ANSI: declarations in the header
        for piece in re.split(r",(?=\s*(?:input|output|inout)\b)", header):
            d = _DECL.search(piece)
            if d:
                for name in re.split(r"\s*,\s*", d[4].strip()):
                    ports[name] = Port(d[1], _width(d[3]))
        return ports
    names = [n.strip() for n in header.split(",") if n.strip()]
    decls = {}
    for d in _DECL.finditer(rest):
        for name in re.split(r"\s*,\s*", d[4].strip()):
            decls[name] = Port(d[1], _width(d[3]))
    for name in names:
        if name not in decls:
            raise FlowError(f"port `{name}` of `{top}` has no input/output declaration")
        ports[name] = decls[name]
    return ports


def check_ports(ports, top):
    """FlowError naming what `top` lacks or has wrong; else the extra ports {name: Port}."""
    missing = [n for n in REQUIRED_PORTS if n not in ports]
    if missing:
        raise FlowError(f"top `{top}` lacks port{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(missing)} (the accelerator's AXI ports, "
                        f"hw.host.vivado.REQUIRED_PORTS)")
    unknown = [n for n, p in ports.items() if p.width is None]
    if unknown:
        raise FlowError(f"top `{top}`: port{'s' if len(unknown) > 1 else ''} "
                        f"{', '.join(unknown)} have no literal [msb:lsb] width")
    wrong = []
    for name, (direction, width) in REQUIRED_PORTS.items():
        p = ports[name]
        if p.direction != direction or p.width != width:
            wrong.append(f"{name} is {p.direction} {p.width} bit, needs {direction} {width} bit")
    if wrong:
        raise FlowError(f"top `{top}`: " + "; ".join(wrong))
    return {n: p for n, p in ports.items() if n not in REQUIRED_PORTS}


# ------------------------------------------------------------------------------------------------
# Board pins (constraints/zc706.py)

def platform():
    from constraints.zc706 import ZC706Platform
    return ZC706Platform()


def part_name(plat=None):
    """xc7z045ffg900-2, from the platform's device, package and speed."""
    plat = plat or platform()
    return f"{plat.device}{plat.package}-{plat.speed}"


def parse_pin_map(items):
    """["PORT=res:num[:sub][,res:num...]", ...] -> {PORT: [(res, num, sub|None), ...]}."""
    out = {}
    for item in items or ():
        port, sep, specs = item.partition("=")
        if not sep or not port.strip() or not specs.strip():
            raise FlowError(f"--pin {item!r}: expected PORT=RESOURCE:NUMBER[:SUBSIGNAL][,...]")
        refs = []
        for spec in specs.split(","):
            parts = spec.strip().split(":")
            if len(parts) not in (2, 3) or not parts[1].isdigit():
                raise FlowError(f"--pin {item!r}: {spec!r} is not RESOURCE:NUMBER[:SUBSIGNAL]")
            refs.append((parts[0], int(parts[1]), parts[2] if len(parts) == 3 else None))
        out[port.strip()] = refs
    return out


def _resource_pins(plat, res, num, sub):
    """[(LOC, {attr: value})] of a single-ended resource (or one of its subsignals)."""
    from amaranth.build import DiffPairs, Pins, ResourceError
    try:
        r = plat.lookup(res, num)
    except ResourceError:
        raise FlowError(f"--pin: the ZC706 platform has no resource {res}:{num}") from None
    attrs = dict(r.attrs)
    node = r
    if sub is not None:
        subs = [s for s in r.ios if getattr(s, "name", None) == sub]
        if not subs:
            raise FlowError(f"--pin: resource {res}:{num} has no subsignal {sub}")
        node = subs[0]
        attrs.update(node.attrs)
    ios = [io for io in node.ios if isinstance(io, (Pins, DiffPairs))]
    if len(ios) != 1 or not isinstance(ios[0], Pins):
        raise FlowError(f"--pin: {res}:{num}{':' + sub if sub else ''} is not one single-ended "
                        f"pin group (differential or compound resources need a clock buffer or a "
                        f"subsignal; use --xdc)")
    if ios[0].invert:
        raise FlowError(f"--pin: {res}:{num} is active low; the flow does not insert inverters")
    return [(name, attrs) for name in ios[0].names]


def pin_constraints(pin_map, extra_ports, plat=None):
    """[(port bit name, LOC, attrs)] for the mapped ports; FlowError on width or name mismatch."""
    plat = plat or platform()
    out = []
    for port, refs in pin_map.items():
        if port not in extra_ports:
            raise FlowError(f"--pin: `{port}` is not an extra port of the top "
                            f"(extra ports: {', '.join(extra_ports) or 'none'})")
        pins = [p for ref in refs for p in _resource_pins(plat, *ref)]
        width = extra_ports[port].width
        if width != len(pins):
            raise FlowError(f"--pin: `{port}` is {width} bits wide, the resources give "
                            f"{len(pins)} pins")
        for bit, (loc, attrs) in enumerate(pins):
            if "IOSTANDARD" not in attrs:
                raise FlowError(f"--pin: pin {loc} of `{port}` has no IOSTANDARD in the platform")
            out.append((port if width == 1 else f"{port}[{bit}]", loc, attrs))
    return out


# ------------------------------------------------------------------------------------------------
# The files

def _hex(x):
    return f"0x{x:08X}"


def period_ns(clock_mhz):
    return 1000.0 / clock_mhz


def xdc_text(top, clock_mhz, pins):
    lines = [
        f"# {top}.xdc: generated by python -m hw.host.vivado (Corki-HW ZC706 board flow). Do not edit.",
        f"# Fabric clock: FCLK_CLK0 of the Zynq PS is aclk, {clock_mhz:g} MHz. processing_system7's",
        "# own XDC names this clock clk_fpga_0 at the frequency the PS really makes; this",
        "# restates it at the requested frequency (build.tcl stops if the PS would run faster than requested,",
        "# and checks in the routed design that this period is the one in force).",
        f"create_clock -name clk_fpga_0 -period {period_ns(clock_mhz):.3f} "
        f"[get_pins {{{BD_NAME}_i/{PS_CELL}/inst/PS7_i/FCLKCLK[0]}}]",
        "set_input_jitter clk_fpga_0 0.300",
        "",
    ]
    if pins:
        lines.append("# Board pins the top uses (constraints/zc706.py, via --pin):")
        for port, loc, attrs in pins:
            lines.append(f"set_property LOC {loc} [get_ports {{{port}}}]")
            for k, v in attrs.items():
                lines.append(f"set_property {k} {v} [get_ports {{{port}}}]")
        lines.append("set_false_path -to [get_ports -quiet {"
                     + " ".join(p for p, _, _ in pins) + "}]")
        lines.append("set_false_path -from [get_ports -quiet {"
                     + " ".join(p for p, _, _ in pins) + "}]")
    else:
        lines.append("# Board pins: none (the PS drives the accelerator; DDR and MIO are the PS's).")
    return "\n".join(lines) + "\n"


def _decl(name, port):
    rng = f" [{port.width - 1}:0]" if port.width and port.width > 1 else ""
    return f"{port.direction} wire{rng} {name}"


def wrapper_verilog(top, ports, irq):
    """TOP_bd: TOP's ports with Vivado interface attributes, plus tkeep on both streams (unless
    TOP has them): s_axis_tkeep is ignored (the DMA sends whole words), m_axis_tkeep all ones."""
    info = {}
    for name in list(REQUIRED_PORTS) + ["s_axis_tkeep", "m_axis_tkeep"]:
        if name not in ("aclk", "aresetn"):
            bus, sig = name.rsplit("_", 1)
            kind = "aximm" if bus == "s_axil" else "axis"
            info[name] = f"xilinx.com:interface:{kind}:1.0 {bus} {sig.upper()}"
    param = {
        "aclk": "XIL_INTERFACENAME aclk, ASSOCIATED_BUSIF s_axil:s_axis:m_axis, "
                "ASSOCIATED_RESET aresetn",
        "aresetn": "XIL_INTERFACENAME aresetn, POLARITY ACTIVE_LOW",
        "s_axil_awaddr": "XIL_INTERFACENAME s_axil, PROTOCOL AXI4LITE, DATA_WIDTH 32",
        "s_axis_tdata": "XIL_INTERFACENAME s_axis",
        "m_axis_tdata": "XIL_INTERFACENAME m_axis",
    }
    info["aclk"] = "xilinx.com:signal:clock:1.0 aclk CLK"
    info["aresetn"] = "xilinx.com:signal:reset:1.0 aresetn RST"
    if irq:
        info[irq] = f"xilinx.com:signal:interrupt:1.0 {irq} INTERRUPT"
        param[irq] = f"XIL_INTERFACENAME {irq}, SENSITIVITY LEVEL_HIGH"
    added = {n: Port(d, 4) for n, d in (("s_axis_tkeep", "input"), ("m_axis_tkeep", "output"))
             if n not in ports}
    decls = []
    for name, port in list(ports.items()) + list(added.items()):
        attrs = ""
        if name in info:
            attrs += f'  (* X_INTERFACE_INFO = "{info[name]}" *)\n'
        if name in param:
            attrs += f'  (* X_INTERFACE_PARAMETER = "{param[name]}" *)\n'
        decls.append(attrs + "  " + _decl(name, port))
    lines = [
        f"// {top}_bd: generated by python -m hw.host.vivado (Corki-HW ZC706 board flow). Do not edit.",
        f"// `{top}` with Vivado's interface attributes, for the block design's module reference.",
        f"module {top}_bd (",
        ",\n".join(decls),
        ");",
    ]
    if "m_axis_tkeep" in added:
        lines.append("  assign m_axis_tkeep = 4'hf;   // every byte of every word is valid")
    conns = ",\n".join(f"    .{n}({n})" for n in ports)
    lines += [f"  {top} core (\n{conns}\n  );", "endmodule"]
    return "\n".join(lines) + "\n"


def _tcl_list(items):
    return "[list " + " ".join(items) + "]"


def build_tcl(top, clock_mhz, ports, irq, pins, extra_xdc):
    """The Vivado batch script (project mode, block design)."""
    external = {}                                   # extra port -> width, made external (--pin)
    for port, _, _ in pins:
        base = port.split("[")[0]
        external[base] = ports[base]
    ext_cmds = []
    for name, port in external.items():
        rng = f" -from {port.width - 1} -to 0" if port.width > 1 else ""
        d = {"input": "I", "output": "O", "inout": "IO"}[port.direction]
        ext_cmds.append(f"create_bd_port -dir {d}{rng} {name}")
        ext_cmds.append(f"connect_bd_net [get_bd_ports {name}] [get_bd_pins $core/{name}]")
    n_irq = 3 if irq else 2
    irq_cmds = [
        "connect_bd_net [get_bd_pins $dma/mm2s_introut] [get_bd_pins $irqs/In0]",
        "connect_bd_net [get_bd_pins $dma/s2mm_introut] [get_bd_pins $irqs/In1]",
    ]
    if irq:
        irq_cmds.append(f"connect_bd_net [get_bd_pins $core/{irq}] [get_bd_pins $irqs/In2]")
    table = []
    for name in list(REQUIRED_PORTS) + ["s_axis_tkeep", "m_axis_tkeep"]:
        if name in ("aclk", "aresetn"):
            table.append(f"    {name:16s} {name:8s} {'CLK' if name == 'aclk' else 'RST'}")
        else:
            bus, sig = name.rsplit("_", 1)
            table.append(f"    {name:16s} {bus:8s} {sig.upper()}")
    if irq:
        table.append(f"    {irq:16s} {irq:8s} INTERRUPT")
    xdc_files = [f"$here/{top}.xdc"] + [f"$here/{Path(x).name}" for x in extra_xdc]
    return TCL_TEMPLATE.format(
        version=VIVADO_VERSION, top=top, part=part_name(), clock_mhz=f"{clock_mhz:g}",
        period=f"{period_ns(clock_mhz):.3f}", bd=BD_NAME, ps=PS_CELL, core=CORE_CELL,
        accel_base=_hex(ACCEL_BASE), accel_range=ACCEL_RANGE, dma_base=_hex(DMA_BASE),
        dma_range=DMA_RANGE, dma_len=DMA_LENGTH_BITS, n_irq=n_irq,
        irq_cmds="\n".join(irq_cmds), ext_cmds="\n".join(ext_cmds) or "# (no board pins)",
        xdc_files=_tcl_list(xdc_files), port_table="\n".join(table),
    )


# The TCL: str.format fields in single braces, TCL braces doubled.
TCL_TEMPLATE = r"""# build.tcl: generated by python -m hw.host.vivado (Corki-HW ZC706 board flow). Do not edit.
# Written for Vivado {version}; IP versions come from the installed catalog.
# Run from anywhere: vivado -mode batch -source build.tcl   (run.sh does exactly this)
# Products: {top}.bit, {top}.xsa, address_map.txt, reports/ next to this script.

set here [file normalize [file dirname [info script]]]
set top {top}
set part {part}
set clock_mhz {clock_mhz}
set period_ns {period}
set jobs 4
if {{[info exists ::env(CORKI_VIVADO_JOBS)]}} {{ set jobs $::env(CORKI_VIVADO_JOBS) }}
puts "Corki-HW board flow: Vivado [version -short] (script written for {version}), part $part, aclk $clock_mhz MHz"

proc corki_ip {{name}} {{
    # the newest version of xilinx.com:ip:$name in this Vivado's catalog
    set defs [get_ipdefs -all -filter "VLNV =~ xilinx.com:ip:${{name}}:* && UPGRADE_VERSIONS == \"\""]
    if {{[llength $defs] == 0}} {{ set defs [get_ipdefs -all "xilinx.com:ip:${{name}}:*"] }}
    if {{[llength $defs] == 0}} {{ error "Corki-HW: IP $name is not in this Vivado's catalog" }}
    set vlnv [lindex [lsort -dictionary $defs] end]
    puts "Corki-HW: $name -> $vlnv"
    return $vlnv
}}

# ---- project --------------------------------------------------------------------------------
create_project -force corki_zc706 $here/vivado -part $part
set board_part [lindex [lsort -dictionary [get_board_parts -quiet "xilinx.com:zc706:part0:*"]] end]
if {{$board_part ne ""}} {{ set_property board_part $board_part [current_project] }}
add_files -norecurse [list $here/$top.v $here/${{top}}_bd.v]
add_files -fileset constrs_1 -norecurse {xdc_files}
# the clock and pin constraints name cells inside the block design's IP, which synthesis sees as
# out-of-context black boxes: implementation applies them (and the check below reads them back)
set_property used_in_synthesis false [get_files {xdc_files}]
update_compile_order -fileset sources_1

# ---- block design ---------------------------------------------------------------------------
create_bd_design {bd}

set ps [create_bd_cell -type ip -vlnv [corki_ip processing_system7] {ps}]
if {{$board_part ne ""}} {{
    apply_bd_automation -rule xilinx.com:bd_rule:processing_system7 -config {{make_external "FIXED_IO, DDR" apply_board_preset "1" Master "Disable" Slave "Disable"}} $ps
    set preset "board part $board_part"
}} elseif {{![catch {{set_property CONFIG.preset {{ZC706}} $ps}}]}} {{
    apply_bd_automation -rule xilinx.com:bd_rule:processing_system7 -config {{make_external "FIXED_IO, DDR" apply_board_preset "0" Master "Disable" Slave "Disable"}} $ps
    set preset "processing_system7's built-in ZC706 preset"
}} else {{
    error "Corki-HW: neither the ZC706 board files nor processing_system7's ZC706 preset are available; install the ZC706 board files (Vivado Store, Boards) and run again"
}}
puts "Corki-HW: PS configuration from $preset"
# what the accelerator needs on top of the preset
set_property -dict [list \
    CONFIG.PCW_USE_M_AXI_GP0 {{1}} \
    CONFIG.PCW_USE_S_AXI_HP0 {{1}} \
    CONFIG.PCW_S_AXI_HP0_DATA_WIDTH {{64}} \
    CONFIG.PCW_EN_CLK0_PORT {{1}} \
    CONFIG.PCW_EN_RST0_PORT {{1}} \
    CONFIG.PCW_FPGA0_PERIPHERAL_FREQMHZ $clock_mhz \
    CONFIG.PCW_USE_FABRIC_INTERRUPT {{1}} \
    CONFIG.PCW_IRQ_F2P_INTR {{1}} \
] $ps
set actual_mhz [get_property CONFIG.PCW_ACT_FPGA0_PERIPHERAL_FREQMHZ $ps]
puts "Corki-HW: FCLK_CLK0 requested $clock_mhz MHz, the PS makes $actual_mhz MHz"
if {{$actual_mhz > $clock_mhz * 1.001}} {{
    error "Corki-HW: FCLK_CLK0 would run at $actual_mhz MHz, faster than the $clock_mhz MHz the design is constrained for; choose a frequency the PS can make (IO PLL / integer divisors, e.g. 100, 125, 142.857, 166.667, 200)"
}} elseif {{$actual_mhz < $clock_mhz * 0.999}} {{
    puts "WARNING: Corki-HW: FCLK_CLK0 runs at $actual_mhz MHz, below the constrained $clock_mhz MHz (timing is checked at $clock_mhz MHz)"
}}

set rst [create_bd_cell -type ip -vlnv [corki_ip proc_sys_reset] rst_aclk]

# The accelerator (module reference to the wrapper). Its ports: port, block-design interface (or
# signal), role. ${{top}}_bd.v binds each port to its interface with X_INTERFACE_INFO, and the
# connect_bd_intf_net / connect_bd_net commands below wire the interfaces; checked here first.
set corki_ports {{
{port_table}
}}
set f [open $here/${{top}}_bd.v]; set wrapper [read $f]; close $f
foreach {{port intf role}} $corki_ports {{
    if {{[string first " $intf $role\"" $wrapper] < 0 || ![regexp "\\m$port\\M" $wrapper]}} {{
        error "Corki-HW: ${{top}}_bd.v does not bind $port to $intf $role"
    }}
}}
set core [create_bd_cell -type module -reference ${{top}}_bd {core}]
foreach intf {{s_axil s_axis m_axis}} {{
    if {{[get_bd_intf_pins -quiet $core/$intf] eq ""}} {{
        error "Corki-HW: IP integrator did not infer interface $intf on $core (see ${{top}}_bd.v)"
    }}
}}
set dma [create_bd_cell -type ip -vlnv [corki_ip axi_dma] dma]
set_property -dict [list \
    CONFIG.c_include_sg {{0}} \
    CONFIG.c_sg_length_width {{{dma_len}}} \
    CONFIG.c_m_axi_mm2s_data_width {{32}} \
    CONFIG.c_m_axis_mm2s_tdata_width {{32}} \
    CONFIG.c_m_axi_s2mm_data_width {{32}} \
    CONFIG.c_s_axis_s2mm_tdata_width {{32}} \
    CONFIG.c_mm2s_burst_size {{16}} \
    CONFIG.c_s2mm_burst_size {{16}} \
] $dma
set smc_gp0 [create_bd_cell -type ip -vlnv [corki_ip smartconnect] smc_gp0]
set_property -dict [list CONFIG.NUM_SI {{1}} CONFIG.NUM_MI {{2}}] $smc_gp0
set smc_hp0 [create_bd_cell -type ip -vlnv [corki_ip smartconnect] smc_hp0]
set_property -dict [list CONFIG.NUM_SI {{2}} CONFIG.NUM_MI {{1}}] $smc_hp0
set irqs [create_bd_cell -type ip -vlnv [corki_ip xlconcat] irq_concat]
set_property -dict [list CONFIG.NUM_PORTS {{{n_irq}}}] $irqs

# clock (FCLK_CLK0 = aclk) and reset (PS reset -> proc_sys_reset -> aresetn, active low)
connect_bd_net -net aclk [get_bd_pins $ps/FCLK_CLK0] \
    [get_bd_pins $ps/M_AXI_GP0_ACLK] [get_bd_pins $ps/S_AXI_HP0_ACLK] \
    [get_bd_pins $rst/slowest_sync_clk] [get_bd_pins $core/aclk] \
    [get_bd_pins $dma/s_axi_lite_aclk] [get_bd_pins $dma/m_axi_mm2s_aclk] [get_bd_pins $dma/m_axi_s2mm_aclk] \
    [get_bd_pins $smc_gp0/aclk] [get_bd_pins $smc_hp0/aclk]
connect_bd_net [get_bd_pins $ps/FCLK_RESET0_N] [get_bd_pins $rst/ext_reset_in]
connect_bd_net -net aresetn [get_bd_pins $rst/peripheral_aresetn] \
    [get_bd_pins $core/aresetn] [get_bd_pins $dma/axi_resetn]
connect_bd_net [get_bd_pins $rst/interconnect_aresetn] \
    [get_bd_pins $smc_gp0/aresetn] [get_bd_pins $smc_hp0/aresetn]

# control: M_AXI_GP0 -> accelerator registers (s_axil) and the DMA's registers
connect_bd_intf_net [get_bd_intf_pins $ps/M_AXI_GP0] [get_bd_intf_pins $smc_gp0/S00_AXI]
connect_bd_intf_net [get_bd_intf_pins $smc_gp0/M00_AXI] [get_bd_intf_pins $core/s_axil]
connect_bd_intf_net [get_bd_intf_pins $smc_gp0/M01_AXI] [get_bd_intf_pins $dma/S_AXI_LITE]
# data: DDR -> DMA MM2S -> s_axis; m_axis -> DMA S2MM -> DDR, through S_AXI_HP0
connect_bd_intf_net [get_bd_intf_pins $dma/M_AXIS_MM2S] [get_bd_intf_pins $core/s_axis]
connect_bd_intf_net [get_bd_intf_pins $core/m_axis] [get_bd_intf_pins $dma/S_AXIS_S2MM]
connect_bd_intf_net [get_bd_intf_pins $dma/M_AXI_MM2S] [get_bd_intf_pins $smc_hp0/S00_AXI]
connect_bd_intf_net [get_bd_intf_pins $dma/M_AXI_S2MM] [get_bd_intf_pins $smc_hp0/S01_AXI]
connect_bd_intf_net [get_bd_intf_pins $smc_hp0/M00_AXI] [get_bd_intf_pins $ps/S_AXI_HP0]
# interrupts -> IRQ_F2P
{irq_cmds}
connect_bd_net [get_bd_pins $irqs/dout] [get_bd_pins $ps/IRQ_F2P]
# board pins the top uses (--pin)
{ext_cmds}

# addresses: accelerator registers and DMA registers in GP0's space, DDR for the DMA
assign_bd_address -offset {accel_base} -range {accel_range} -target_address_space [get_bd_addr_spaces $ps/Data] [get_bd_addr_segs $core/s_axil/*] -force
assign_bd_address -offset {dma_base} -range {dma_range} -target_address_space [get_bd_addr_spaces $ps/Data] [get_bd_addr_segs $dma/S_AXI_LITE/*] -force
assign_bd_address
set map [open $here/address_map.txt w]
puts $map "# Corki-HW on the ZC706: address map as assigned (space segment offset range)"
foreach space [get_bd_addr_spaces -of_objects [get_bd_cells [list $ps $dma]]] {{
    foreach seg [get_bd_addr_segs -quiet -of_objects $space] {{
        puts $map "[get_property NAME $space] [get_property NAME $seg] [get_property OFFSET $seg] [get_property RANGE $seg]"
    }}
}}
close $map

validate_bd_design
# FCLK_RESET0_N is active low, and so must proc_sys_reset's input be after propagation
if {{[get_property CONFIG.C_EXT_RESET_HIGH $rst] != 0}} {{
    error "Corki-HW: proc_sys_reset takes FCLK_RESET0_N as active high; aresetn would be wrong"
}}
save_bd_design
set bd_file [get_files {bd}.bd]
generate_target all $bd_file
make_wrapper -files $bd_file -top -import
set_property top {bd}_wrapper [current_fileset]
update_compile_order -fileset sources_1

# ---- synthesis, implementation, bitstream ---------------------------------------------------
proc corki_run {{run args}} {{
    launch_runs $run -jobs $::jobs {{*}}$args
    wait_on_run $run
    if {{[get_property PROGRESS [get_runs $run]] ne "100%" || [string match "*ERROR*" [get_property STATUS [get_runs $run]]]}} {{
        error "Corki-HW: $run failed: [get_property STATUS [get_runs $run]] (log: [get_property DIRECTORY [get_runs $run]]/runme.log)"
    }}
}}
corki_run synth_1
corki_run impl_1 -to_step write_bitstream

file mkdir $here/reports
open_run impl_1
set clk [get_clocks -quiet clk_fpga_0]
if {{$clk eq "" || abs([get_property PERIOD $clk] - $period_ns) > 0.001}} {{
    error "Corki-HW: the fabric clock clk_fpga_0 is not constrained at $period_ns ns in the routed design (clocks: [get_clocks -quiet])"
}}
report_timing_summary -max_paths 10 -file $here/reports/timing_summary.rpt
report_utilization -file $here/reports/utilization.rpt
report_utilization -hierarchical -file $here/reports/utilization_hierarchical.rpt
report_clocks -file $here/reports/clocks.rpt
report_drc -file $here/reports/drc.rpt
set wns [get_property SLACK [get_timing_paths -max_paths 1 -nworst 1 -setup]]
set whs [get_property SLACK [get_timing_paths -max_paths 1 -nworst 1 -hold]]
puts "Corki-HW: worst setup slack $wns ns, worst hold slack $whs ns at $clock_mhz MHz"
if {{$wns < 0 || $whs < 0}} {{
    error "Corki-HW: timing not met at $clock_mhz MHz (setup $wns ns, hold $whs ns; reports/timing_summary.rpt); no bitstream handed off"
}}
file copy -force [get_property DIRECTORY [get_runs impl_1]]/{bd}_wrapper.bit $here/$top.bit
write_hw_platform -fixed -include_bit -force -file $here/$top.xsa
puts "Corki-HW: wrote $here/$top.bit and $here/$top.xsa (address map: $here/address_map.txt)"
"""


RUN_SH = """#!/bin/sh
# run.sh: generated by python -m hw.host.vivado (Corki-HW ZC706 board flow).
# Needs Vivado (the TCL was written for {version}) on PATH, or AMARANTH_ENV_VIVADO naming a
# script that puts it there (e.g. .../Vivado/{version}/settings64.sh).
set -e
cd "$(dirname "$0")"
if [ -n "$AMARANTH_ENV_VIVADO" ]; then . "$AMARANTH_ENV_VIVADO"; fi
vivado -mode batch -source build.tcl -nojournal -log vivado.log
"""


def instructions(out, top, clock_mhz):
    out = Path(out)
    return "\n".join([
        f"Vivado build tree for the ZC706 (part {part_name()}, aclk = FCLK_CLK0 at {clock_mhz:g} MHz) "
        f"in {out}/",
        "On a machine with Vivado on PATH (the TCL was written for Vivado "
        f"{VIVADO_VERSION}; 2020.1 or newer), run:",
        f"    sh {out}/run.sh        (= cd {out} && vivado -mode batch -source build.tcl)",
        "Products:",
        f"    {out}/{top}.bit          bitstream",
        f"    {out}/{top}.xsa          hardware hand-off (write_hw_platform -fixed -include_bit) "
        "for PetaLinux / a bare-metal BSP",
        f"    {out}/address_map.txt   as assigned (accelerator registers {_hex(ACCEL_BASE)}, "
        f"AXI DMA {_hex(DMA_BASE)})",
        f"    {out}/reports/          timing, utilization, clocks, DRC; the project is {out}/vivado/",
    ])


# ------------------------------------------------------------------------------------------------
# The tree

def build_plan(verilog, top="corki_axi", clock_mhz=100.0, pin_map=None, extra_xdc=()):
    """The whole tree as an amaranth.build.run.BuildPlan (script `run`: run.sh / run.bat absent).
    `verilog` is the Verilog text; FlowError if the top is unusable."""
    from amaranth.build.run import BuildPlan
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", top):
        raise FlowError(f"top {top!r} is not a plain Verilog identifier")
    if not (0 < clock_mhz <= 250):
        raise FlowError(f"--clock-mhz {clock_mhz:g}: FCLK_CLK0 must be in (0, 250] MHz")
    ports = parse_ports(verilog, top)
    extra = check_ports(ports, top)
    irq = next((n for n in IRQ_NAMES if n in extra and extra[n].direction == "output"
                and extra[n].width == 1), None)
    pin_map = dict(pin_map or {})
    if irq in pin_map:
        irq = None
    pins = pin_constraints(pin_map, {n: p for n, p in extra.items() if n != irq})
    plan = BuildPlan(script="run")
    plan.add_file(f"{top}.v", verilog)
    plan.add_file(f"{top}_bd.v", wrapper_verilog(top, ports, irq))
    plan.add_file(f"{top}.xdc", xdc_text(top, clock_mhz, pins))
    for x in extra_xdc:
        plan.add_file(Path(x).name, Path(x).read_text())
    plan.add_file("build.tcl", build_tcl(top, clock_mhz, ports, irq, pins, extra_xdc))
    plan.add_file("run.sh", RUN_SH.format(version=VIVADO_VERSION))
    plan.add_file("README.txt", instructions(".", top, clock_mhz) + "\n")
    plan.warnings = []
    for name, port in extra.items():
        if name == irq or name in pin_map or name in ("s_axis_tkeep", "m_axis_tkeep"):
            continue
        fate = "tied to 0 by the block design" if port.direction == "input" else "left open"
        plan.warnings.append(f"extra port `{name}` ({port.direction}) is not wired: {fate} "
                             f"(map it to a board pin with --pin {name}=RESOURCE:NUMBER)")
    return plan


def build(verilog, top="corki_axi", out="build/zc706", clock_mhz=100.0, pin_map=None,
          extra_xdc=()):
    """Write the tree and run it (needs Vivado): Amaranth's LocalBuildProducts, for
    `ZC706Platform().toolchain_program(products, top)` or `products.get(f"{top}.xsa")`."""
    return build_plan(verilog, top, clock_mhz, pin_map, extra_xdc).execute_local(out)


def write_tree(verilog_path, top, out, clock_mhz=100.0, pin_map=None, extra_xdc=()):
    """Write the tree under `out`; returns the plan (its .warnings say what is not wired)."""
    plan = build_plan(Path(verilog_path).read_text(), top, clock_mhz, pin_map, extra_xdc)
    out = Path(out)
    plan.extract(out)
    (out / "run.sh").chmod(0o755)
    return plan


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m hw.host.vivado", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--verilog", required=True, help="the accelerator's Verilog (top and below)")
    ap.add_argument("--top", default="corki_axi", help="top module (default corki_axi)")
    ap.add_argument("--out", required=True, help="directory for the build tree")
    ap.add_argument("--clock-mhz", type=float, default=100.0,
                    help="FCLK_CLK0 = aclk frequency in MHz (default 100)")
    ap.add_argument("--pin", action="append", default=[], metavar="PORT=RES:N[:SUB][,...]",
                    help="put an extra top port on board pins of constraints/zc706.py, e.g. "
                         "--pin heartbeat=led:0 (repeatable)")
    ap.add_argument("--xdc", action="append", default=[], help="an extra XDC file to add")
    ap.add_argument("--run", action="store_true",
                    help="run Vivado on the tree if `vivado` is on PATH")
    args = ap.parse_args(argv)
    try:
        if not Path(args.verilog).is_file():
            raise FlowError(f"--verilog {args.verilog}: no such file")
        plan = write_tree(args.verilog, args.top, args.out, args.clock_mhz,
                          parse_pin_map(args.pin), args.xdc)
    except FlowError as e:
        print(f"hw.host.vivado: error: {e}", file=sys.stderr)
        return 1
    for w in plan.warnings:
        print(f"hw.host.vivado: warning: {w}", file=sys.stderr)
    vivado = shutil.which("vivado")
    print(instructions(args.out, args.top, args.clock_mhz))
    if not args.run:
        if vivado:
            print(f"(vivado found at {vivado}: add --run to run it here)")
        return 0
    if not vivado and "AMARANTH_ENV_VIVADO" not in os.environ:
        print("vivado is not on PATH here, so nothing was run: run the command above on a "
              "machine that has it.")
        return 0
    print(f"Running Vivado ({vivado or '$AMARANTH_ENV_VIVADO'}) in {args.out} ...", flush=True)
    rc = subprocess.call(["sh", "run.sh"], cwd=args.out)
    out = Path(args.out)
    for f in (out / f"{args.top}.bit", out / f"{args.top}.xsa"):
        print(f"{f}: {'written' if f.is_file() else 'MISSING'}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
