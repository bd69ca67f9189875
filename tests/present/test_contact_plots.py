"""The insertion-region figure (toolkit.present.contact_plots)."""

import dataclasses

from toolkit.present.contact_plots import ROUTE_LABELS, region_figure, region_plot
from toolkit.spec import load_design
from toolkit.spec.system_file import default_system_path
from toolkit.study.contact import insertion_study


def test_the_legend_names_the_routes_of_every_panel(tmp_path):
    rep = insertion_study(load_design(default_system_path()), samples=8, grid=(3, 2, 2), worst_case=False)
    pair = rep["pairs"]["insertion"]
    pts = list(pair["region"]["points"])
    # a route only the second panel has (the legend used to list the first panel's alone)
    t1 = max(p.tilt for p in pts)
    only = next(r for r in ROUTE_LABELS if r not in {p.route for p in pts})
    k = next(i for i, p in enumerate(pts) if p.tilt == t1)
    pts[k] = dataclasses.replace(pts[k], route=only)
    pair = {**pair, "region": {**pair["region"], "points": pts}}
    fig = region_plot(pair, simulated=[{"lateral_mm": 5.0, "height_mm": 45.0, "tilt_deg": 0.0, "inserted": True}])
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    routes = {p.route for p in pts}
    assert {ROUTE_LABELS[r] for r in routes} <= set(texts) and ROUTE_LABELS[only] in texts
    assert len(texts) == len(set(texts))                       # each label once
    assert "DART: inserted" in texts and "approach envelope" in texts
    out = region_figure(pair, tmp_path / "r.png")
    assert out.stat().st_size > 10_000
