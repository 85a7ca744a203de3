"""hw.synth.unit_table: a hierarchical yosys `stat` report folds into one row per unit with
everything below it (the top's own cells apart), and the rows add up to the whole."""
import json

from hw.synth import logic_depth, parse_stat, unit_table

STAT = """
=== top ===
   Number of cells:                 7
     FDRE                            3
     LUT2                            2
     top.a                           1
     top.b                           1

=== top.a ===
   Number of cells:                 5
     DSP48E1                         1
     LUT6                            4
     top.a.mac0                      1

=== top.a.mac0 ===
   Number of cells:                 3
     DSP48E1                         2
     FDRE                            1

=== top.b ===
   Number of cells:                 2
     RAM32M                          1
     RAMB18E1                        1

=== design hierarchy ===

   top                               1
     top.a                           1
"""


def test_units_fold_their_submodules_and_add_up():
    rows = unit_table(STAT, 1)
    assert rows["top.a"] == {"LUT": 4, "LUT_ram": 0, "FF": 1, "DSP48E1": 3, "BRAM36": 0}
    assert rows["top.b"] == {"LUT": 4, "LUT_ram": 4, "FF": 0, "DSP48E1": 0, "BRAM36": 0.5}
    assert rows["top (top glue)"] == {"LUT": 2, "LUT_ram": 0, "FF": 3, "DSP48E1": 0,
                                      "BRAM36": 0}
    assert sum(r["DSP48E1"] for r in rows.values()) == 3
    assert parse_stat(STAT)["LUT"] >= 0


def test_json_writes_the_synthesis_totals_and_depth(tmp_path, monkeypatch):
    """`python -m hw.synth --json OUT.json` writes exactly the five totals of the run."""
    import json
    import hw.synth as hs
    res = {**parse_stat(STAT.split("=== design hierarchy")[0]), "longest_path": 26, "longest_path_cells": ["LUT6"] * 26,
           "seconds": 1, "top": "axil"}
    monkeypatch.setattr(hs, "synthesize", lambda robot, top, yosys=None: (res, tmp_path))
    out = tmp_path / "sub" / "OUT.json"
    assert hs.main(["--top", "axil", "--json", str(out)]) == 0
    totals = json.loads(out.read_text())
    assert totals == {"LUT": res["LUT"], "FF": 4, "DSP48E1": 3, "BRAM36": 0.5, "depth": 26}


def _netlist(tmp_path, cells):
    """A mapped netlist of `cells` {name: (type, {port: (direction, [bits])})} for logic_depth."""
    design = {"modules": {"top": {"attributes": {"top": 1}, "cells": {
        name: {"type": kind, "parameters": {},
               "port_directions": {p: d for p, (d, _) in ports.items()},
               "connections": {p: bits for p, (_, bits) in ports.items()}}
        for name, (kind, ports) in cells.items()}}}}
    path = tmp_path / "netlist.json"
    path.write_text(json.dumps(design))
    return path


def test_a_block_ram_ends_the_paths_into_it_and_starts_one_at_its_read(tmp_path):
    """FF -> LUT -> RAMB18E1 -> LUT -> LUT -> FF: the block RAM registers its address, so the
    deepest path is its read and two LUTs (3 levels), not the four cells in a row; with three
    LUTs before it and one after, the path into it (3 LUTs) is the deepest."""
    lut = lambda i, o: ("LUT1", {"I0": ("input", [i]), "O": ("output", [o])})

    def chain(before, after):
        cells = {"ff0": ("FDRE", {"Q": ("output", [2])})}
        for k in range(before):
            cells[f"b{k}"] = lut(2 + k, 3 + k)
        cells["ram"] = ("RAMB18E1", {"ADDRARDADDR": ("input", [2 + before]),
                                     "DOADO": ("output", [100])})
        for k in range(after):
            cells[f"a{k}"] = lut(100 + k, 101 + k)
        cells["ff1"] = ("FDRE", {"D": ("input", [100 + after])})
        return logic_depth(_netlist(tmp_path, cells))

    assert chain(1, 2) == (3, ["RAMB18E1", "LUT1", "LUT1"])
    assert chain(3, 1) == (3, ["LUT1", "LUT1", "LUT1"])
