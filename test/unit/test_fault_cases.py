"""The fault-injection catalogue names tests that exist, and every safety test is in it."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
INTEGRATION = ROOT / "test" / "integration"


def _cases() -> dict[str, Any]:
    spec = importlib.util.spec_from_file_location("fault_cases", INTEGRATION / "fault_cases.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return dict(module.CASES)


def _functions(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}


def test_each_case_names_an_existing_test_that_records_it() -> None:
    for key, case in _cases().items():
        test = case.test
        if not test:
            continue
        file, function = test.split("::")
        path = INTEGRATION / file
        assert function in _functions(path), f"{key}: no {function} in {file}"
        source = ast.get_source_segment(
            path.read_text(encoding="utf-8"),
            next(
                n
                for n in ast.parse(path.read_text(encoding="utf-8")).body
                if isinstance(n, ast.FunctionDef) and n.name == function
            ),
        )
        assert source is not None and f'"{key}"' in source, f"{function} does not record {key}"


def test_every_safety_test_is_catalogued() -> None:
    named = {c.test for c in _cases().values()}
    for function in _functions(INTEGRATION / "test_safety.py"):
        if function.startswith("test_"):
            assert f"test_safety.py::{function}" in named, function
