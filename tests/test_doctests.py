"""Every docstring example in the package runs (STYLE.md point 11).

The modules are found by walking the imported ``doublecover`` package, so a
module that is added, moved or renamed is picked up without a list to keep,
and the examples run against the same code the other tests import (src
layout or editable install alike).
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import doublecover


def package_modules() -> list[str]:
    """Every module of the package except ``__main__`` (importing it runs the CLI)."""
    names = [doublecover.__name__]
    names += [m.name for m in pkgutil.walk_packages(doublecover.__path__,
                                                    prefix=f"{doublecover.__name__}.")]
    return sorted(n for n in names if n.rpartition(".")[2] != "__main__")


def examples(name: str) -> list[doctest.DocTest]:
    """The docstring tests of module ``name`` that hold at least one example."""
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, name)
    return [t for t in tests if t.examples]


MODULES_WITH_EXAMPLES = [n for n in package_modules() if examples(n)]


def test_the_walk_finds_every_module_and_their_examples() -> None:
    names = set(package_modules())
    assert {"doublecover.pipeline", "doublecover.routing.split",
            "doublecover.routing.baselines", "doublecover.cli"} <= names
    assert {"doublecover.routing.split", "doublecover.routing.baselines",
            "doublecover.decomposition"} <= set(MODULES_WITH_EXAMPLES)


@pytest.mark.parametrize("name", MODULES_WITH_EXAMPLES)
def test_module_doctests(name: str) -> None:
    tests = examples(name)
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
