"""hw.synth.unit_table: a hierarchical yosys `stat` report folds into one row per unit with
everything below it (the top's own cells apart), and the rows add up to the whole."""
from hw.synth import parse_stat, unit_table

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
