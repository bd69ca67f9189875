"""The public face: ``import toolkit as tf`` gives every documented name, with docs."""

from __future__ import annotations

import inspect
import subprocess
import sys

import pytest

import toolkit as tf

EXPECTED = {"load_system", "load_design", "report", "tune", "check", "run_sweep", "worst_case", "radius",
            "certify", "domain", "simulate", "document", "System", "Design", "ControlLaw", "ErrorBox",
            "holds", "DEFAULT_MARGIN", "TaskfnError", "ConfigError", "InputError"}


def test_all_lists_the_documented_entry_points():
    assert EXPECTED <= set(tf.__all__)
    assert tf.__all__ == sorted(set(tf.__all__), key=tf.__all__.index)  # no duplicates


@pytest.mark.parametrize("name", sorted(set(tf.__all__) - {"__version__", "DEFAULT_MARGIN"}))
def test_every_public_name_resolves_and_is_documented(name):
    obj = getattr(tf, name)
    assert obj is not None
    assert inspect.getdoc(obj), f"toolkit.{name} has no docstring"


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        tf.nope  # noqa: B018


def test_import_toolkit_is_cheap_no_heavy_imports():
    code = "import sys, toolkit; print(sorted(m for m in ('casadi', 'cvxpy', 'dartpy', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def test_positivity_rule_is_one_named_margin_and_ge():
    assert tf.DEFAULT_MARGIN == 1e-9
    assert tf.holds(tf.DEFAULT_MARGIN) and not tf.holds(tf.DEFAULT_MARGIN * (1 - 1e-6))
    assert not tf.holds(1e-13)   # a point contact's rounding never "holds"
