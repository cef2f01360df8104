"""The README's Python example runs as written."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

import opg  # noqa: F401  (the installed wheel: a missing one is a failure, not a skip)

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    section = README.read_text().split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    # The first Python block is the runnable example (the opg.datasets one needs a dataset).
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert out.startswith("2 "), out
    assert (tmp_path / "home.fused").stat().st_size > 0
