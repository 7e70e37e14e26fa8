"""``imac demo``: the main job end to end on built-in (simulated) data, with a report.

Simulate the ``demo`` warehouse (people, vehicles, pallets that come and go, doors), write it
as a CARMEN log, build the iMac map from that log through the same reader a real log takes
(with snapshots for Fig. 4, and once more without recency for Fig. 7), evaluate both maps and
the baseline occupancy grid against the truth, export ROS maps and nav2 costmap masks, draw
every figure, localise the end of the run against the map of its first part (drifting
odometry, both likelihood models) and write ``report.md`` that shows them with the tables.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from .config import MapConfig
from .mapfile import atomic_write

__all__ = ["run_demo"]


def run_demo(output: Path, *, scans: int | None = None, seed: int = 7,
             echo: Callable[[str], None] = print) -> Path:
    """Run the demo into ``output``; return the path of the report."""
    from .build import build_map
    from .evaluate import evaluate
    from .export.formats import export_layers
    from .plotting import write_figures
    from .sim import get_preset
    from .sim.files import simulate_to

    t0 = time.perf_counter()
    output.mkdir(parents=True, exist_ok=True)
    preset = get_preset("demo")
    n = scans or preset.n_scans
    echo(f"[1/8] simulating the demo warehouse: {n:,} scans (seed {seed})")
    logp, truthp = simulate_to("demo", output / "sim", seed=seed, scans=n, resolution=0.05)
    marks = sorted({max(1, n // 10), max(2, n * 4 // 10)})
    echo(f"[2/8] building the map from {logp.name} (snapshots at {marks})")
    config = MapConfig.robust(resolution=0.05, max_range=15.0)
    maps_dir = output / "maps"
    m = build_map([logp], maps_dir / "demo.npz", config, reader_options={},
                  snapshots=marks, echo=echo)
    norec = build_map([logp], maps_dir / "demo_no_recency.npz", config.replace(recency=False),
                      reader_options={}, echo=echo)
    echo("[3/8] evaluating against the ground truth")
    result = evaluate(m, truthp)
    result_norec = evaluate(norec, truthp)
    with atomic_write(output / "evaluation.json", "w") as fh:
        json.dump({"recency": result.to_dict(), "no_recency": result_norec.to_dict()}, fh,
                  indent=2)
    echo(result.format_table())
    echo("[4/8] exporting ROS maps, nav2 costmap masks and a ROS 2 bag")
    ros = output / "ros"
    exported = []
    for layer in ("static_map", "occupancy", "baseline_map"):
        exported += export_layers(m, [layer], "ros", ros / layer)
    exported += export_layers(m, ["dynamics_cost"], "ros", ros / "dynamics_cost", mode="raw")
    exported += export_layers(m, [], "costmap", ros / "speed_mask", kind="speed")
    exported += export_layers(m, [], "costmap", ros / "keepout_mask", kind="keepout")
    exported += export_layers(m, ["static_map", "occupancy", "dynamics_cost", "classes"],
                              "bag", ros / "layers_bag")
    echo("[5/8] drawing the figures")
    from .map import IMacMap

    snaps = [IMacMap.load(maps_dir / f"demo_scan{k}.npz") for k in marks] + [m]
    figs = write_figures(m, output / "figures", snapshots=snaps,
                         snapshot_labels=[f"after {s.n_scans:,} scans" for s in snaps],
                         without_recency=norec)
    from .viewer import write_viewer

    viewer = write_viewer(m, output / "viewer.html", title="imac demo map")
    echo(f"      viewer page -> {viewer} (open it in a browser: imac view works offline)")
    echo("[6/8] time of day: wall-clock schedules with 24 bins")
    # a day and a half for the full demo (a cell's hours before its first change fall back to
    # the whole-day chain: the second pass over them fills those bins); a short demo (tests)
    # takes a proportionally short one
    hourly = _time_of_day(output, seed, echo, days=1.5 if scans is None else
                          min(1.0, max(n / preset.n_scans, 0.05)))
    echo("[7/8] localising the end of the run against the map of its first part")
    loc = _localisation(maps_dir / f"demo_scan{marks[-1]}.npz", logp, output, seed,
                        last=min(1000, max(n // 3, 10)))
    figs["localization"] = loc["figure"]
    echo(f"  {loc['scans']} scans: RMSE {loc['imac']['rmse_m']:.3f} m (iMac), "
         f"{loc['baseline']['rmse_m']:.3f} m (baseline)")
    echo("[8/8] writing the report")
    report = output / "report.md"
    text = _report(m, norec, result, result_norec, figs, exported, output,
                   time.perf_counter() - t0, n, seed, viewer, hourly, loc)
    with atomic_write(report, "w") as fh:
        fh.write(text)
    echo(f"done in {time.perf_counter() - t0:.0f} s")
    return report


def _time_of_day(output: Path, seed: int, echo: Callable[[str], None], days: float = 1.0
                 ) -> dict[str, object]:
    """``days`` of :mod:`imac.sim.daily` (door open 07-19 h, pallets at night) built with 24
    time bins: the hour-by-hour strip and a door's per-hour curve."""
    import numpy as np

    from .map import IMacMap
    from .plotting import write_hourly_figures
    from .sim.daily import simulate_daily

    sim = simulate_daily("daily", seed=seed, days=days, scan_period=4.0)
    m = IMacMap(MapConfig.robust(resolution=0.1, time_bins=24))
    sim.integrate_into(m)
    m.save(output / "maps" / "daily_24bins.npz")
    door = sim.world.doors[0].box
    x = 0.5 * (door[0] + door[2])
    face = door[1] + 0.02  # the row of cells holding the door's inner face (what a laser sees)
    box = (x - 0.5, face, x + 0.5, face)
    figs = write_hourly_figures(m, "stationary_occupied", output / "figures", box=box)
    s = m.summary()["time_bins"]
    r0, c0 = m.row_col(box[0], box[1])
    r1, c1 = m.row_col(box[2], box[3])
    t0 = float(sim.times[0])
    midnight = np.floor(t0 / 86400.0) * 86400.0
    per_hour = []
    for h in range(24):
        v = m.layer("stationary_occupied", time=midnight + (h + 0.5) * 3600.0)
        per_hour.append(float(np.nanmean(v[r0:r1 + 1, c0:c1 + 1])))
    whole = float(np.nanmean(m.layer("stationary_occupied")[r0:r1 + 1, c0:c1 + 1]))
    echo(f"      {sim.n_scans:,} scans; door P(occupied) 03:00 {per_hour[3]:.2f}, 12:00 "
         f"{per_hour[12]:.2f} (whole day {whole:.2f})")
    return {"figs": figs, "scans": sim.n_scans, "days": days, "per_hour": per_hour,
            "whole": whole, "box": box, "cells_with_bins": s["cells_with_bins"] if s else 0,
            "bytes_per_cell": m.summary()["bytes_per_cell"]}


def _localisation(map_path: Path, log: Path, output: Path, seed: int,
                  last: int = 1000) -> dict:  # type: ignore[type-arg]
    """Localise the last ``last`` scans of ``log`` against ``map_path`` (a snapshot of the first
    part of the run) with drifting odometry; both models; a TUM file and a figure."""
    import dataclasses

    import numpy as np

    from .io import open_scans
    from .localization import LocalizationConfig, localize, pose_errors, write_tum
    from .map import IMacMap
    from .plotting import write_trajectory_figure
    from .sim import drifting_odometry

    scans = list(open_scans(log))[-last:]
    truth = np.array([s.pose for s in scans])  # the demo's logged poses are the true ones
    odo = drifting_odometry(truth, seed=seed)
    fed = [dataclasses.replace(s, pose=tuple(p)) for s, p in zip(scans, odo, strict=True)]
    m = IMacMap.load(map_path)
    cfg = LocalizationConfig()
    out: dict = {"scans": len(scans), "map_scans": m.n_scans,  # type: ignore[type-arg]
                 "dead_reckoning": pose_errors(odo - odo[0] + truth[0], truth)}
    est_imac = None
    for model in ("imac", "baseline"):
        est = list(localize(m, fed, initial_pose=tuple(truth[0]), model=model, config=cfg))
        poses = np.array([e.pose for e in est])
        out[model] = pose_errors(poses, truth)
        out[model]["unsure"] = float(np.mean([e.unsure for e in est]))
        if model == "imac":
            est_imac = poses
            write_tum(output / "localization.tum", [e.time for e in est], poses)
    out["figure"] = write_trajectory_figure(
        m, {"true poses": truth, "localised (iMac model)": est_imac,
            "dead reckoning": odo - odo[0] + truth[0]},
        output / "figures" / "localization.png",
        title=f"last {len(scans)} scans localised against the map of the first {m.n_scans:,}")
    return out


def _report(m, norec, result, result_norec, figs, exported, output: Path, seconds: float,
            n: int, seed: int, viewer: Path, hourly: dict | None = None,  # type: ignore[type-arg]
            loc: dict | None = None  # type: ignore[type-arg]
            ) -> str:  # type: ignore[no-untyped-def]
    s = m.summary()
    rel = lambda p: Path(p).relative_to(output).as_posix()  # noqa: E731
    lines = [
        "# imac demo report",
        "",
        f"A simulated warehouse ({n:,} scans, seed {seed}) with people and vehicles (dynamic),",
        "pallets and roller cages that stay for long periods and then move (semi-static) and",
        "doors that are mostly closed (door-like), mapped with iMac from the CARMEN log the",
        "simulator wrote, and scored against the simulator's per-cell ground truth.",
        "The map uses the `robust` preset, as `imac build` does: the defaults plus",
        "exits-only effective events and the class thresholds calibrated for them",
        "(`MapConfig.robust()`; `MapConfig()` is the basic model, docs/EVALUATION.md).",
        f"Everything here took {seconds:.0f} s.",
        "",
        f"Map: {s['width']} x {s['height']} cells at {s['resolution']} m, "
        f"{s['observed_cells']:,} observed, {s['gated_cells']:,} with at least "
        f"{s['min_observations']} observations.",
        "",
        f"**Look at the map**: [`{rel(viewer)}`]({rel(viewer)}), one self-contained page "
        "(open it in a browser, offline): every layer by name with its legend, pan and zoom",
        "to single cells, and a cell inspector (counts, rates, class, stationary probability,",
        "mixing time, predicted occupancy). `imac view maps/demo.npz` serves the same page.",
        "",
        "## Evaluation (recency weighting on, the default)",
        "",
        "```",
        result.format_table(),
        "```",
        "",
        "## Evaluation without recency weighting",
        "",
        "```",
        result_norec.format_table(),
        "```",
        "",
    ]
    if loc is not None:
        dr = loc["dead_reckoning"]
        lines += ["## Localisation against the map", "",
                  f"The last {loc['scans']:,} scans, localised against the map of the first "
                  f"{loc['map_scans']:,} (pallets moved, doors changed and people walked "
                  "since), with odometry drifting as wheel odometry does (dead reckoning "
                  f"alone ends up to {dr['max_m']:.1f} m off):", "",
                  "| model | RMSE (m) | max (m) | heading RMSE (deg) | unsure |",
                  "|---|---|---|---|---|"]
        for k in ("imac", "baseline"):
            e = loc[k]
            lines.append(f"| {k} | {e['rmse_m']:.3f} | {e['max_m']:.3f} | "
                         f"{e['heading_rmse_deg']:.2f} | {100 * e['unsure']:.1f} % |")
        lines.append("")
    lines += [
        "## Figures",
        "",
    ]
    captions = {
        "fig4_rates": "Fig. 4: lambda_entry (log) and lambda_exit at three points of the run; "
                      "grey: state observed fewer than 100 times.",
        "fig5_histogram": "Fig. 5: histogram of (lambda_entry, lambda_exit) with the Table I "
                          "regions.",
        "fig6_occupancy": "Fig. 6: current occupancy / standard occupancy grid / static map.",
        "fig7_recency": "Fig. 7: static map with and without recency weighting.",
        "fig8_activity": "Fig. 8: timescale activity for N = 8, 16, 32.",
        "classes": "Functional classes (Table I, refined by the objects).",
        "objects": "Objects from cells that change together (layer `object_class`; "
                   "`m.objects()` lists them): doors (thin groups of slow cells that "
                   "changed in bursts, in a wall line), pallets (the other such groups, and "
                   "things put down on the floor), moving (floor people and vehicles "
                   "crossed, even once), noise (changes that make none of these), flicker "
                   "(surfaces whose cells change a few at a time).",
        "localization": "Localisation (`imac localize`): the last scans of the run tracked "
                        "against the map of its first part with drifting odometry "
                        "(`localization.tum`).",
    }
    for key, path in figs.items():
        lines += [f"**{captions.get(key, key)}**", "", f"![{key}]({rel(path)})", ""]
    objs = m.objects()
    if objs:
        from .objects import OBJECT_CLASS_NAMES

        counts = {name: sum(o.object_class == c for o in objs)
                  for c, name in OBJECT_CLASS_NAMES.items() if c}
        lines += ["## Objects", "",
                  f"{m.events().shape[0]:,} changes of cells recorded, grouped into "
                  + ", ".join(f"{v:,} {k}" for k, v in counts.items()) + " objects. "
                  "The largest doors, pallets and moving objects:", "",
                  "| id | class | cells | bounding box (m) | changes | first / last scan |",
                  "|---|---|---|---|---|---|"]
        for c in (1, 2, 3):
            top = sorted((o for o in objs if o.object_class == c), key=lambda o: -o.cells)[:3]
            for o in top:
                bb = ", ".join(f"{v:.1f}" for v in (o.bbox_m or ()))
                lines.append(f"| {o.id} | {o.class_name} | {o.cells} | {bb} | {o.changes} | "
                             f"{o.first_scan} / {o.last_scan} |")
        lines.append("")
    if hourly:
        b = hourly["box"]
        lines += [
            "## Time of day (24 bins)",
            "",
            f"A simulated {hourly['days']:g} days ({hourly['scans']:,} scans, one every 4 s, "
            "Unix times from 12:00 UTC across midnight): the dock doors are open 07-19 h "
            "and shut at night, half of the pallet slots hold a pallet from 22 h to 06 h, "
            "people work 08-18 h and one patrols at night. Built with "
            "`MapConfig.robust(time_bins=24)` (`imac build --time-bins 24`); "
            f"{hourly['cells_with_bins']:,} cells keep per-hour chains, "
            f"{hourly['bytes_per_cell']:.1f} bytes per cell.",
            "",
            "| hour | " + " | ".join(f"{h:02d}" for h in range(0, 24, 2)) + " | whole day |",
            "|---|" + "---|" * 13,
            "| door P(occupied) | " + " | ".join(
                f"{hourly['per_hour'][h]:.2f}" for h in range(0, 24, 2))  # type: ignore[index]
            + f" | {hourly['whole']:.2f} |",
            "",
            f"(mean `stationary_occupied` over the cells of the door's inner face, x "
            f"{b[0]:.1f}..{b[2]:.1f} m at y {b[1]:.2f} m, from `m.layer(name, time=t)`; the "
            "run starts at 12:00, so the first afternoon's hours are answered by the whole "
            "day for cells that had not changed yet)",
            "",
        ]
        for p in hourly["figs"]:  # type: ignore[attr-defined]
            lines += [f"![{Path(p).stem}]({rel(p)})", ""]
    lines += ["## Exports", ""]
    lines += [f"- `{rel(p)}`" for p in exported]
    lines += ["", "Load `ros/static_map.yaml` with nav2's map_server; `ros/keepout_mask.yaml` "
              "and `ros/speed_mask.yaml` are costmap-filter masks (see their "
              "`*_filter_info.yaml`).", ""]
    return "\n".join(lines)
