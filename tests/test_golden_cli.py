"""Behaviour pinned across the reorganisation of issue 13: a fixed set of CLI commands
(``tests/golden_cli.py``) must write files identical byte for byte to those recorded before
the package moved (``tests/golden/``), with the same exit code and the same printed summary
(wall times and paths masked)."""

from __future__ import annotations

import pytest

from building_sway.cli import main

import golden_cli


@pytest.mark.parametrize("name", sorted(golden_cli.CASES))
def test_cli_output_identical_to_golden(name, tmp_path):
    code, out = golden_cli.run_case(name, tmp_path, main)
    golden = golden_cli.GOLDEN / name
    assert code == int((golden / "exit_code").read_text())
    assert out == (golden / "stdout.txt").read_text()
    for f in golden_cli.CASES[name][1]:
        got = (tmp_path / f).read_bytes()
        want = (golden / f.split("/")[-1]).read_bytes()
        assert got == want, f"{name}: {f} differs from tests/golden/{name}"
