"""``taskfn contact``: the contact phase of a design and its insertion region (§5.2, eq. 28).

Thin: load the design, call :func:`toolkit.study.contact.insertion_study`,
print the equilibria (face, chamfer, wall), the region and one verdict; exit 0
when the approach envelope lies inside the insertion region, 1 when it does
not, 2 on bad input.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from toolkit.analysis import contact_phase as cp
from toolkit.cli._common import check_output_path, emit_json, parse_envelope
from toolkit.errors import InputError

console = Console()


def _grid(text: str) -> tuple[int, int, int]:
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or min(vals) < 1:
        raise InputError(f"--grid must be three integers ≥ 1 (lateral, height, tilt), got {text!r}")
    return vals  # type: ignore[return-value]


def _table(c: str, p: dict) -> Table:
    f, ch, w, g = p["face"], p["chamfer"], p["wall"], p["gains"]
    t = Table(title=f"contact phase of '{c}' (sensor '{p['sensor']}')")
    for col in ("where", "quantity", "value", "limit"):
        t.add_column(col)
    row = t.add_row
    t.add_row = lambda *cells: row(*(escape(x) for x in cells))  # keep the [units]
    t.add_row("face", "normal force N [N]", f"{f.normal_force:.3g}", f"held ≥ axial dead-zone {g.dz_n:.3g}")
    t.add_row("", "friction μ_max·N [N]", f"{f.friction_force:.3g}", f"lateral dead-zone {g.dz_force:.3g}")
    t.add_row("", "moment (corner + friction) [N·m]", f"{f.moment:.3g}", f"torque dead-zone {g.dz_torque:.3g}")
    t.add_row("", "peg rests off the axis [mm]", f"{f.x_rest_min * 1e3:.2g}–{f.x_rest * 1e3:.2g}",
              f"lead-in {f.lead_in * 1e3:.3g}")
    t.add_row("chamfer", "contact force [N]", f"{ch['normal_force_N']:.3g}", "")
    t.add_row("", "tilt at entry [°]", f"{ch['tilt_deg']:.2g}", f"{ch['entry_tilt_limit_deg']:.2g}")
    t.add_row("", "tilt at the torque dead-zone [°]", f"{ch['threshold_tilt_deg']:.2g}",
              f"{ch['entry_tilt_limit_deg']:.2g}")
    t.add_row("", "wedging tilt (Whitney; vs the goal's tilt) [°]", f"{ch['wedging_tilt_deg']:.2g}",
              f"at μ_max {g.mu:.2g}")
    e = p["entry"]
    t.add_row("entrance", "push / needed at the corner [N]", f"{e['push_N']:.3g} / {e['needed_N']:.3g}",
              f"ratio ≥ {cp.ENTRY_PUSH_SAFETY:g}")
    t.add_row("wall", "lateral force [N]", f"{w['lateral_force_N']:.3g}", "")
    t.add_row("", "descent stalls above bottom [mm]", f"{w['stall_above_bottom_mm']:.2g}", "")
    return t


def _jsonable(rep: dict) -> dict:
    out = {"ok": rep["ok"], "samples": rep["samples"], "k_max_N_per_m": rep["k_max_N_per_m"], "t_r_s": rep["t_r_s"],
           "pairs": {}}
    for c, p in rep["pairs"].items():
        out["pairs"][c] = {"sensor": p["sensor"], "envelope": p["envelope"], "face": p["face"].as_dict(),
                           "chamfer": p["chamfer"], "wall": p["wall"], "entry": p["entry"], "verdict": p["verdict"],
                           "largest_envelope": p["largest"], "taught_goal": p.get("taught_goal"),
                           "gains": vars(p["gains"]),
                           "region": [{"lateral_mm": q.lateral * 1e3, "height_mm": q.height * 1e3,
                                       "tilt_deg": float(np.degrees(q.tilt)), "landing_offset_mm": q.landing_offset * 1e3,
                                       "route": q.route, "inserts": q.inserts, "peak_force_N": q.peak_force}
                                      for q in p["region"]["points"]]}
    return out


def contact(
    design: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    envelope: str | None = typer.Option(None, "--envelope",
                                        help="Approach envelope LATERAL,HEIGHT,TILT in mm, mm, deg "
                                             "(default: the design's, else Fig. 9's 40,85,6)."),
    grid: str = typer.Option("9,5,3", "--grid", help="Grid points of the region: lateral,height,tilt."),
    plot: Path | None = typer.Option(None, "--plot", help="Write the region figure (.png, .svg, .pdf)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON instead of the table."),
    json_file: Path | None = typer.Option(None, "-o", "--output", "--json-file",
                                            help="Also write the JSON to this file (--json-file: the former spelling)."),
) -> None:
    """Contact equilibria and insertion region: exit 0 if the design inserts from the whole envelope."""
    from toolkit.spec.design_file import load_design
    from toolkit.spec.system_file import default_system_path
    from toolkit.study.contact import insertion_study

    env, grd = (parse_envelope(envelope) if envelope is not None else None), _grid(grid)
    check_output_path(json_file)
    check_output_path(plot)
    d = load_design(design if design is not None else default_system_path())
    rep = insertion_study(d, envelope=env, grid=grd, largest=True)
    if plot is not None:
        from toolkit.present.contact_plots import region_figure

        for c, p in rep["pairs"].items():
            region_figure(p, plot if len(rep["pairs"]) == 1 else plot.with_stem(f"{plot.stem}_{c}"))
    if not emit_json(_jsonable(rep), json_out, json_file):
        for c, p in rep["pairs"].items():
            console.print(_table(c, p))
            routes = Counter(q.route for q in p["region"]["points"])
            console.print("region: " + ", ".join(f"{n} {r}" for r, n in routes.most_common()))
            v = p["verdict"]
            console.print(escape(("INSERTS   " if v["holds"] else "FAILS     ") + f"'{c}': {v['note']}"))
            if not v["holds"]:
                console.print(escape(f"largest envelope that inserts: {p['envelope_verdict']['note']}"))
            tg = p.get("taught_goal")
            if tg is not None:
                more = (f"; teach from ≥ {tg['teach_images_needed']} averaged images (teach_images) for ≤ "
                        f"{tg['target_m'] * 1e3:.2g} mm" if tg["teach_images_needed"] > tg["teach_images"] else "")
                console.print(escape(f"not in the region: the goal taught from {tg['teach_images']} image{'s' if tg['teach_images'] > 1 else ''} with "
                                     f"{tg['pixel_noise_px']:g} px noise puts the tip {tg['tip_median_m'] * 1e3:.2g} "
                                     f"mm (median), "
                                     f"{tg['tip_p90_m'] * 1e3:.2g} mm (90 %) off the axis (lead-in "
                                     f"{p['work_piece'].lead_in * 1e3:.3g} mm){more}"))
    if not rep["ok"]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``contact`` to ``app``."""
    app.command("contact")(contact)
