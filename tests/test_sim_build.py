"""hw/build.py's Verilog cache key: derived from what the generator imports, so a change to
any of those files (also one imported only transitively) regenerates the design."""
from pathlib import Path

from hw import build
from hw.build import ROOT, design_key, generator_files

TSCTC = ROOT / "golden/tsctc.py"


def edited(monkeypatch, target):
    """Make `target`'s content read as changed (one comment line appended) for this test."""
    real = Path.read_bytes

    def read_bytes(self):
        data = real(self)
        return data + b"\n# edited\n" if self.resolve() == target else data
    monkeypatch.setattr(Path, "read_bytes", read_bytes)


def test_key_files_are_walked_from_imports_and_include_transitive_golden_tsctc():
    files = generator_files()
    assert TSCTC in files
    # Transitive: neither hw/build.py nor the top it builds names golden.tsctc; the pose
    # model (golden/fixed/dataflow/pose.py) does, and the walk reaches it through hw/ and
    # golden/fixed/.
    assert "tsctc" not in (ROOT / "hw/build.py").read_text()
    assert "tsctc" not in (ROOT / "hw/dataflow/top.py").read_text()
    assert "golden.tsctc" in (ROOT / "golden/fixed/dataflow/pose.py").read_text()
    assert ROOT / "golden/fixed/dataflow/pose.py" in files and ROOT / "hw/datapath/engine.py" in files
    # Derived, not a folder glob: files the generator never imports are left out.
    assert ROOT / "golden/bench.py" not in files
    assert not any(p.is_relative_to(ROOT / "tests") for p in files)


def test_key_changes_when_golden_tsctc_changes(monkeypatch):
    before = design_key("panda")
    edited(monkeypatch, TSCTC)
    assert design_key("panda") != before


def test_key_is_unchanged_by_a_file_the_generator_does_not_import(monkeypatch):
    before = design_key("panda")
    edited(monkeypatch, ROOT / "golden/bench.py")
    assert design_key("panda") == before
    assert build._source_digest() == build._source_digest()     # stable between calls
