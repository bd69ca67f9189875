"""`taskfn report` reuses its robustness section for the same inputs (issue 14: a report in seconds)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from toolkit.present.robust_reports import robustness_section
from toolkit.spec import load_system


def _untimed(x):
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if k != "time_s"}
    return [_untimed(v) for v in x] if isinstance(x, list) else x


def test_robustness_section_is_reused_only_for_the_same_inputs(tmp_path, monkeypatch):
    monkeypatch.setenv("TASKFN_CACHE", str(tmp_path))
    system = load_system()
    first = robustness_section(system, n_samples=64, per_parameter=False)
    again = robustness_section(system, n_samples=64, per_parameter=False)
    assert (first["cached"], again["cached"]) == (False, True)
    strip = lambda s: {k: v for k, v in s.items() if k != "cached"}  # noqa: E731
    assert strip(again) == strip(first)
    assert len(list(tmp_path.glob("robust_*.json"))) == 1
    # other options, another law (damping) or no cache: computed again
    assert robustness_section(system, n_samples=32, per_parameter=False)["cached"] is False
    damped = dataclasses.replace(system, law=system.law.replace(damping={n: 2.0 * np.asarray(v, float)
                                                                          for n, v in system.law.damping.items()}))
    other = robustness_section(damped, n_samples=64, per_parameter=False)
    assert other["cached"] is False
    assert robustness_section(system, n_samples=64, per_parameter=False, cache=False)["cached"] is False
    # --recompute ("refresh"): computed again AND stored, so a stale file does not survive it
    stored = next(tmp_path.glob("robust_*.json")).stat().st_mtime_ns
    assert robustness_section(system, n_samples=64, per_parameter=False, cache="refresh")["cached"] is False
    assert max(f.stat().st_mtime_ns for f in tmp_path.glob("robust_*.json")) > stored
    # a damaged cache file is recomputed, not trusted
    for f in tmp_path.glob("robust_*.json"):
        f.write_text("{not json", encoding="utf-8")
    redo = robustness_section(system, n_samples=64, per_parameter=False)
    # the NLPs and bisections are deterministic: a new run differs only in its timings
    assert redo["cached"] is False and _untimed(strip(redo)) == _untimed(strip(first))
    json.dumps(redo)


def test_report_of_a_25d_system_is_the_directional_test(capsys):
    # taskfn report on the shipped 2.5-D example: every output's nominal and sampled directional margin, one verdict
    from toolkit import cli
    from toolkit.spec.system_file import example_25d_system_path

    assert cli.main(["report", str(example_25d_system_path()), "--samples", "4"]) == 0
    out = capsys.readouterr().out
    assert "2.5-D cameras — the directional test" in out and "camera (2.5d)" in out
    assert "PASS  every stability condition holds (5 matrices; wrist semi-definite as expected)" in out
    from toolkit.present.report import build_report

    rep = build_report(load_system(example_25d_system_path()), n_samples=4)
    assert rep["kind"] == "directional" and abs(rep["nominal"]["left"] - 1.0) < 1e-4
    assert set(rep["sampled"]["results"]) == {"left", "right", "wrist", "cover", "insertion"}
    json.dumps(rep)


def test_robustness_section_in_forked_workers_equals_the_serial_run():
    """The outputs' searches are independent and deterministic: two forked workers give the serial results,
    and sharing one problem per output gives what the separate worst-case and radius calls give."""
    import sys

    from toolkit.analysis.robust.radius import robustness_radius
    from toolkit.present import robust_reports as rr
    from toolkit.present.robust_reports import worst_case_report

    system = load_system()
    outs = ("wrist", "insertion", "left")
    tasks = [(o, 256, True) for o in outs]

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k != "time_s"}
        if isinstance(x, list | tuple):
            return [strip(v) for v in x]
        return x

    def js(x):
        return strip(json.loads(json.dumps(x, default=rr._jsonable)))

    serial, how_s = rr._run_tasks(system, tasks, 1)
    forked, how_f = rr._run_tasks(system, tasks, 2)
    assert how_s == "serial" and how_f == ("forked" if sys.platform.startswith("linux") else "serial")
    assert js(forked) == js(serial)
    assert [w["output"] for w, _ in serial] == list(outs) and [r["output"] for _, r in serial] == list(outs)
    # each output separately, every call building its own problem (the code before the sharing)
    for (wc, rad), o in zip(serial, outs, strict=True):
        assert js(wc) == js(worst_case_report(system, [o], condition="sym", n_samples=256)["results"][0])
        ref = robustness_radius(system, o, per_parameter=True).as_dict()
        ref.pop("per_parameter")
        assert js(rad) == js(ref)
