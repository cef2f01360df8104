"""The installed wheel: its version, its stubs, and that the tests run against it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip

REPO = Path(__file__).resolve().parents[2]


def test_the_tests_import_the_installed_package_not_the_source_tree() -> None:
    here = Path(opg.__file__).resolve()
    assert REPO / "python" not in here.parents, here
    assert Path(sys.prefix).resolve() in here.parents, (here, sys.prefix)
    assert (here.parent / "py.typed").is_file() and (here.parent / "_opg.pyi").is_file()


def test_the_version_is_the_crates() -> None:
    import tomllib

    workspace = tomllib.loads((REPO / "Cargo.toml").read_text())["workspace"]["package"]
    crate = tomllib.loads((REPO / "crates" / "opg-py" / "Cargo.toml").read_text())["package"]
    assert crate["version"] == {"workspace": True}
    assert opg.__version__ == workspace["version"]


def test_every_public_name_has_a_docstring() -> None:
    for name in opg.__all__:
        obj = getattr(opg, name)
        if name == "__version__":
            continue
        assert (obj.__doc__ or "").strip(), name
        for attr, member in vars(obj).items() if isinstance(obj, type) else ():
            if not attr.startswith("_"):
                assert (getattr(member, "__doc__", None) or "").strip(), f"{name}.{attr}"
