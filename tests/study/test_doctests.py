"""The Examples sections of the study's docstrings run (slow ones are marked +SKIP with the reason)."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize("module", ["toolkit.study.options", "toolkit.study.tune", "toolkit.study.check"])
def test_docstring_examples_run(module):
    res = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert res.failed == 0
    assert res.attempted > 0
