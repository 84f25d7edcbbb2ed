"""The README's size rule holds: no module over 600 lines, no function over 80.

The rule (README, "Layout") keeps every stage readable in one sitting; this
test keeps the claim true as the code grows.  Exceptions are listed here
with the reason, and the README states them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "doublecover"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
#: (module path relative to src/doublecover, function name) allowed to be longer.
EXCEPTIONS: frozenset[tuple[str, str]] = frozenset()

MODULES = sorted(SRC.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_module_and_its_functions_are_within_the_size_rule(path: Path) -> None:
    text = path.read_text()
    assert text.count("\n") <= MAX_MODULE_LINES, f"{path.name}: {text.count(chr(10))} lines"
    rel = str(path.relative_to(SRC))
    long = [(node.name, node.end_lineno - node.lineno + 1)
            for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno is not None
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
            and (rel, node.name) not in EXCEPTIONS]
    assert not long, f"{rel}: functions over {MAX_FUNCTION_LINES} lines: {long}"
