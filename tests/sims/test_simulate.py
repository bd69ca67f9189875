"""sims.simulate: the library face of ``taskfn simulate`` (build_jobs → run_campaign
→ summarize → write_scenario), on episodes shortened to a fraction of a second."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

import sims
from sims import scenarios
from sims.campaign import run_campaign
from sims.design import load_sim_design
from toolkit.errors import InputError

T_MAX = 0.3  # [s] of simulated time per episode: enough to exercise the pipeline
REAL_BUILD_JOBS = scenarios.build_jobs
#: per-episode numbers that depend on the machine's speed, not on the physics
TIMING = {"realtime_factor"}


@pytest.fixture(scope="module")
def design():
    return load_sim_design()


@pytest.fixture
def tiny_jobs(monkeypatch):
    """The scenario's first two episodes, ``T_MAX`` long."""

    def tiny(name, d, seeds, short=False, calib_scale=1.0, elastic_arm=False, time_constants=None, envelope=None):
        jobs = REAL_BUILD_JOBS(name, d, seeds, short=short, calib_scale=calib_scale, elastic_arm=elastic_arm,
                               time_constants=time_constants, envelope=envelope)[:2]
        return [(label, replace(cfg, t_max=T_MAX), keep) for label, cfg, keep in jobs]

    monkeypatch.setattr(scenarios, "build_jobs", tiny)
    return tiny


def _physics(summary: dict) -> dict:
    """The summary's variants without the timing statistics."""
    return {label: {k: v for k, v in var.items() if k not in TIMING} for label, var in summary["variants"].items()}


@pytest.mark.parametrize("kwargs, match", [
    ({"scenario": "nope"}, "unknown scenario 'nope'"),
    ({"scenario": "cover", "workers": 0}, "workers must be ≥ 1"),
    ({"scenario": "cover", "calib_scale": -1.0}, "calib_scale must be a finite number ≥ 0, got -1.0"),
    ({"scenario": "cover", "calib_scale": float("nan")}, "calib_scale must be a finite number ≥ 0, got nan"),
    ({"scenario": "cover", "seeds": 0}, "seeds must be ≥ 1"),
])
def test_simulate_rejects_bad_arguments(kwargs, match):
    with pytest.raises(InputError, match=match):
        sims.simulate(None, **kwargs)


def test_simulate_is_the_cli_pipeline(design, tiny_jobs, tmp_path):
    calls = []
    s = sims.simulate(design, "insertion", seeds=1, short=True, outdir=tmp_path,
                      progress=lambda done, total: calls.append((done, total)))
    assert calls == [(0, 2), (1, 2), (2, 2)]
    assert s["scenario"] == "insertion" and set(s["variants"]) == {"vision", "combined"}
    # the same steps by hand give the same physics
    jobs = tiny_jobs("insertion", design, 1, short=True)
    ref = scenarios.summarize("insertion", design, jobs, run_campaign(None, jobs, 1, design=design))
    assert _physics(s) == _physics(ref)
    # the files written: the metrics JSON is the summary (JSON-normalised)
    assert str(tmp_path / "insertion_metrics.json") in s["files"]
    metrics = json.loads((tmp_path / "insertion_metrics.json").read_text())
    assert metrics["variants"]["combined"]["peak_force_10ms_N"] == s["variants"]["combined"]["peak_force_10ms_N"]
    assert len(json.loads((tmp_path / "insertion_episodes.json").read_text())) == 2


def test_simulate_without_outdir_writes_nothing_and_workers_do_not_change_results(design, tiny_jobs, tmp_path,
                                                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)
    one = sims.simulate(design, "cover", seeds=1, short=True)
    two = sims.simulate(design, "cover", seeds=1, short=True, workers=2)
    assert one["files"] == [] and list(tmp_path.iterdir()) == []
    assert _physics(one) == _physics(two)


def test_cli_simulate_says_how_to_decide_episodes_still_going_in(tiny_jobs, tmp_path, capsys):
    from toolkit.cli import main

    # the scenario's full episodes (not --short), cut to T_MAX by the fixture: every one times out too short
    rc = main(["simulate", "--scenario", "insertion", "--seeds", "1", "--time-constants", "9", "-o", str(tmp_path)])
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "insertion_metrics.json").read_text())
    ins = next(c for c in m["claims"] if c["claim"] == "inserts")
    assert ins["verdict"] == "UNDECIDED" and "timeout, too short" in ins["detail"]
    assert "still going in at the horizon: try a longer --time-constants (now 9)" in out
    assert rc == 1
    # with --short the option is refused (its episodes have fixed lengths), one line, exit 2
    rc = main(["simulate", "--scenario", "insertion", "--short", "--time-constants", "9", "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "no effect with --short" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_simulate_draws_from_the_envelope_the_design_states(tiny_jobs, tmp_path):
    """``envelope="design"`` reads the design file's ``envelope_<c>`` verdict (written as tune writes
    it, here by hand), names it in the summary and in the claim; a design without one is refused."""
    from sims.scenarios import design_envelope
    from toolkit.errors import ConfigError
    from toolkit.spec.design_file import design_from_system, save_design
    from toolkit.spec.system_file import load_system

    base = design_from_system(load_system())
    v = {"condition": "the largest share …", "holds": True, "value": 0.1, "bound": 0.0, "margin": 0.1,
         "unit": "share", "kind": "claim", "note": "hand-made", "envelope_lateral_mm": 4.0,
         "envelope_height_mm": 80.0, "envelope_tilt_deg": 0.5}
    path = tmp_path / "d.toml"
    save_design(base.replace(verdicts={"envelope_insertion": v}), path)
    d = load_sim_design(path)
    assert design_envelope(d) == {"lateral_mm": 4.0, "height_mm": 80.0, "tilt_deg": 0.5}
    s = sims.simulate(d, "large-error", seeds=1, short=True, envelope="design")
    assert s["envelope"]["lateral_mm"] == 4.0 and "design" in s["envelope"]["source"]
    claim = next(c for c in s["claims"] if c["claim"].startswith("inserts from"))
    assert "4 mm lateral, 40–80 mm above, 0.5°" in claim["claim"]
    with pytest.raises(ConfigError, match="envelope_insertion"):
        sims.simulate(load_sim_design(), "large-error", seeds=1, short=True, envelope="design")
