"""The ``doublecover`` command line: plan, simulate, bench, generate, demo, show, report.

A thin layer over the library: ``main(argv)`` parses, calls, writes files
and turns every :class:`~doublecover.errors.DoubleCoverError` into one line
on stderr and exit code 2.  Existing output files are never overwritten
without ``--force``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from doublecover.errors import DoubleCoverError, InvalidScenarioError
from doublecover.scenario import PAPER_WORKSPACE, Scenario, TeamParams

EXIT_USAGE = 2
EXIT_INTERNAL = 3


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error instead of a usage dump."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


class UserError(DoubleCoverError):
    """A problem with the command line itself (paths, existing outputs)."""


# ----------------------------------------------------------------- helpers

def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed must be >= 0 (numpy's rule), got {value}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _sweep_angle(text: str) -> float | str:
    """``auto`` or an angle in degrees."""
    return "auto" if text.strip().lower() == "auto" else _finite_float(text)


def _out_files(out: Path, names: Sequence[str], force: bool) -> dict[str, Path]:
    """The output paths in ``out``, refusing to overwrite without ``force``.

    Creates nothing: the folder is made by :func:`_writing_into` only once
    there is something to write, so a failed run leaves no empty folder.
    """
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a folder")
    paths = {n: out / n for n in names}
    existing = [p for p in paths.values() if p.exists()]
    if existing and not force:
        raise UserError(f"{existing[0]} already exists; pass --force to overwrite it "
                        "or choose another --out folder")
    return paths


@contextlib.contextmanager
def _writing_into(out: Path) -> Iterator[None]:
    """Create ``out`` for writing; if writing fails, remove it again if it is new."""
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {out}: {exc.strerror or exc}") from None
    try:
        yield
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise


def _write_text(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None


def _json_text(data: Any) -> str:
    from doublecover.trajectory import json_text

    return json_text(data)


GEOJSON_TYPES = {"FeatureCollection", "Feature", "LineString", "MultiLineString",
                 "GeometryCollection", "Point", "Polygon", "MultiPolygon", "MultiPoint"}


def _scenario_data(p: Path) -> dict[str, Any] | None:
    """The mapping of a YAML/JSON scenario file, or None for a crack map (image, GeoJSON).

    ``.yaml`` / ``.yml`` files are always scenarios; a ``.json`` file is
    GeoJSON if it has a GeoJSON ``type`` or no scenario key, and a scenario
    otherwise.
    """
    from doublecover.scenario import read_mapping_file

    suffix = p.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
        return None
    data = read_mapping_file(p)
    if suffix == ".json":
        if data.get("type") in GEOJSON_TYPES:
            return None
        if not {"workspace", "cracks"} & set(data):
            if "type" in data:
                return None  # GeoJSON of an unsupported type: its reader names it
            raise InvalidScenarioError(
                f"{p.name} is neither a scenario (no 'workspace' or 'cracks') nor GeoJSON "
                "(no 'type')")
    if not data:
        raise InvalidScenarioError(
            f"{p.name} is empty: a scenario file needs 'workspace' and 'cracks'")
    return data


def load_scenario(path: str | Path, *, n_robots: int | None, workspace: Sequence[float] | None,
                  scale: float | None, config: str | None, sweep_angle: float | None,
                  large_image: bool = False, obstacles: str | None = None
                  ) -> tuple[Scenario, dict[str, float]]:
    """A scenario from a crack map or scenario file plus command-line overrides.

    Raster maps are pruned of spurs shorter than the configured ``robot.a``;
    large masks show a progress bar over their tiles on a terminal;
    ``obstacles`` is an obstacle mask for a raster map (same pixel frame,
    non-zero = obstacle).  GeoJSON maps may hold the site and its obstacles.
    Returns the scenario and the time spent extracting cracks [s].
    """
    from doublecover.cracks.io import load_site_map
    from doublecover.scenario import RobotParams, config_sections

    p = Path(path)
    if not p.exists():
        raise InvalidScenarioError(f"cannot read {p}: no such file")
    if p.is_dir():
        raise InvalidScenarioError(f"{p} is a folder, not a crack map")
    if scale is not None and scale <= 0:
        raise InvalidScenarioError(
            f"--scale must be a positive number of metres per pixel, got {scale}")
    # The config's keys override the scenario's own and --robots overrides both;
    # the team is validated once merged (its depots belong to the final size).
    robot_cfg, team_cfg = ({}, {}) if config is None else config_sections(config)
    if n_robots is not None:
        team_cfg["n_robots"] = n_robots
    ws_poly = None if workspace is None else Scenario.rectangle(*workspace)
    timings: dict[str, float] = {}
    data = _scenario_data(p)
    if data is not None:
        if obstacles is not None:
            raise InvalidScenarioError(
                "--obstacles takes a mask for an image map; a scenario file lists its "
                "'obstacles'")
        data = dict(data)
        for key, given in (("robot", robot_cfg), ("team", team_cfg)):
            own = data.get(key) or {}
            if given:
                if not isinstance(own, dict):
                    raise InvalidScenarioError(f"the scenario's '{key}' section must be a mapping")
                data[key] = {**own, **given}
        sc = Scenario.from_dict(data)
        if ws_poly is not None:
            sc = sc.replace(workspace=ws_poly)
    else:
        robot = RobotParams.from_dict(robot_cfg)
        team = TeamParams.from_dict(team_cfg)
        t0 = time.perf_counter()
        site = load_site_map(p, workspace=ws_poly, scale=scale, min_spur=robot.a,
                             obstacles_mask=obstacles, large_image=large_image,
                             progress=sys.stderr.isatty())
        timings["extract"] = time.perf_counter() - t0
        sc = Scenario(workspace=site.workspace, cracks=site.cracks, robot=robot, team=team,
                      name=p.stem, obstacles=site.obstacles)
    if sweep_angle is not None:
        sc = sc.replace(sweep_angle=math.radians(sweep_angle))
    return sc, timings


def write_plan_outputs(plan: Any, files: dict[str, Path]) -> None:
    """plan.json, metrics.json, plan.png, plan.geojson and schedule.csv."""
    from doublecover.plotting.plan import save_plan_figure
    from doublecover.schedule import write_schedule_csv

    # The big files are written piece by piece (a 1,000x site: 234 MB of plan.json,
    # 676 MB of schedule.csv), so an unwritable path fails like _write_text.
    for name, write in (("plan.json", plan.write_json),
                        ("schedule.csv", lambda path: write_schedule_csv(plan, path)),
                        ("plan.geojson", plan.write_geojson)):
        try:
            write(files[name])
        except OSError as exc:
            raise UserError(f"cannot write {files[name]}: {exc.strerror or exc}") from None
    _write_text(files["metrics.json"], _json_text(plan.metrics))
    save_plan_figure(plan, files["plan.png"])


PLAN_FILES = ("plan.json", "metrics.json", "plan.png", "plan.geojson", "schedule.csv")


def _summary(m: dict[str, Any]) -> str:
    return (f"{m['planner']}: N = {m['n_robots']}, path {m['total_path_length_m']:.2f} m "
            f"(>= {m['lower_bound_path_m']:.2f}), task time {m['task_time_s']:.1f} s "
            f"(>= {m['lower_bound_time_s']:.1f}), sensor coverage {m['sensor_coverage']:.4f}, "
            f"filling coverage {m['filling_coverage']:.4f}, conflicts {m['conflicts']} "
            f"(timed {m.get('conflicts_timed', 0)}, waiting {m.get('waiting_s', 0.0):.1f} s), "
            f"planned in {m['planning_time_s']:.2f} s")


# ----------------------------------------------------------------- commands

def cmd_plan(args: argparse.Namespace) -> int:
    from doublecover.pipeline import plan, plan_auto_angle
    from doublecover.regions import plan_regions, resolve_regions

    auto = args.sweep_angle == "auto"
    sc, timings = load_scenario(args.map, n_robots=args.robots, workspace=args.workspace,
                                scale=args.scale, config=args.config,
                                sweep_angle=None if auto else args.sweep_angle,
                                large_image=args.large_image, obstacles=args.obstacles)
    files = _out_files(Path(args.out), PLAN_FILES, args.force)
    if args.jobs is not None and args.jobs < 1:
        raise InvalidScenarioError(f"--jobs must be at least 1, got {args.jobs}")
    k = resolve_regions(sc, args.regions, args.region_work)
    if auto and k > 1:
        raise UserError(f"--sweep-angle auto plans the site whole, but it is cut into {k} "
                        "regions; give an angle, or --regions 1")
    deconflict = not args.no_deconflict
    if auto:
        result = plan_auto_angle(sc, planner=args.planner, seed=args.seed,
                                 extra_timings=timings, deconflict=deconflict)
    elif k > 1:
        result = plan_regions(sc, planner=args.planner, seed=args.seed, regions=k,
                              jobs=args.jobs, scheduler=args.scheduler, extra_timings=timings,
                              deconflict=deconflict)
    else:
        result = plan(sc, planner=args.planner, seed=args.seed, extra_timings=timings,
                      deconflict=deconflict)
    with _writing_into(Path(args.out)):
        write_plan_outputs(result, files)
    print(_summary(result.metrics))
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from doublecover.cracks.generator import demo_scenario
    from doublecover.pipeline import plan

    files = _out_files(Path(args.out), PLAN_FILES, args.force)
    sc = demo_scenario(seed=args.seed, n_robots=args.robots)
    result = plan(sc, planner=args.planner, seed=args.seed, deconflict=True)
    with _writing_into(Path(args.out)):
        write_plan_outputs(result, files)
    print(f"demo: a generated density-80 crack map on the paper's {PAPER_WORKSPACE[0]} m x "
          f"{PAPER_WORKSPACE[1]} m site")
    print(_summary(result.metrics))
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from doublecover.cracks.generator import generate_crack_network

    out = Path(args.out)
    if out.exists() and not args.force:
        raise UserError(f"{out} already exists; pass --force to overwrite it")
    ws = Scenario.rectangle(*(args.workspace or PAPER_WORKSPACE))
    obstacles: tuple[Any, ...] = ()
    if args.obstacles:
        from doublecover.cracks.holey import generate_holey_site

        minx, miny, maxx, maxy = ws.bounds
        holey = generate_holey_site("rect", n_obstacles=args.obstacles, size=(maxx, maxy),
                                    density=args.density, rng=args.seed)
        cracks, obstacles = holey.cracks, holey.obstacles
    else:
        cracks = generate_crack_network(ws, density=args.density,
                                        distribution=args.distribution, rng=args.seed)
    suffix = out.suffix.lower()
    if suffix in (".geojson", ".json"):
        features = [{"type": "Feature", "properties": {"crack": i, "role": "crack"},
                     "geometry": {"type": "LineString", "coordinates": p.tolist()}}
                    for i, p in enumerate(cracks.polylines)]
        if obstacles:
            features.insert(0, {"type": "Feature", "properties": {"role": "site"},
                                "geometry": ws.__geo_interface__})
            features += [{"type": "Feature", "properties": {"role": "obstacle", "obstacle": k},
                          "geometry": ob.__geo_interface__} for k, ob in enumerate(obstacles)]
        _write_text(out, _json_text({"type": "FeatureCollection", "features": features}))
    elif suffix in (".yaml", ".yml"):
        import yaml

        sc = Scenario(workspace=ws, cracks=cracks, name=out.stem, obstacles=obstacles)
        d = sc.to_dict()
        d["workspace"] = [float(v) for v in (args.workspace or PAPER_WORKSPACE)]
        if not obstacles:
            del d["obstacles"]
        _write_text(out, yaml.safe_dump(d, sort_keys=False))
    else:
        raise UserError(f"--out must end in .geojson, .json or .yaml, got {out.name!r}")
    print(f"wrote {out}: {len(cracks.polylines)} cracks, {cracks.length:.2f} m "
          f"({args.distribution}, density {args.density}, seed {args.seed})"
          + (f", {len(obstacles)} obstacles" if obstacles else ""))
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from doublecover.plotting.plan import save_plan_figure
    from doublecover.trajectory import Plan

    plan = Plan.from_file(args.plan)
    out = Path(args.out) if args.out else Path(args.plan).with_suffix(".png")
    if out.exists() and not args.force:
        raise UserError(f"{out} already exists; pass --force to overwrite it or give --out")
    metrics_path = Path(args.plan).with_name("metrics.json")
    if metrics_path.exists():
        try:
            plan = plan.with_metrics(json.loads(metrics_path.read_text(encoding="utf-8")))
            print(_summary(plan.metrics))
        except (json.JSONDecodeError, KeyError):
            pass
    for i, r in enumerate(plan.robots):
        print(f"robot {i + 1}: {len(r.segments)} segments, {r.length:.2f} m, "
              f"{r.duration(plan.scenario.robot):.1f} s")
    save_plan_figure(plan, out)
    print(f"wrote {out}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from doublecover.report import load_report_inputs, render_report

    plan_path = Path(args.plan)
    load_report_inputs(plan_path)  # a missing or broken plan is named before any output
    out = Path(args.out) if args.out else plan_path.with_name("report.html")
    if out.is_dir():
        raise UserError(f"--out {out} is a folder; give the report's file name")
    if out.exists() and not args.force:
        raise UserError(f"{out} already exists; pass --force to overwrite it or give "
                        "another --out")
    text = render_report(plan_path, out)
    with _writing_into(out.parent):
        _write_text(out, text)
    print(f"wrote {out}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from doublecover.control.simulate import simulate_plan, write_simulation_outputs
    from doublecover.trajectory import Plan

    plan = Plan.from_file(args.plan)
    names = ["sim_metrics.json", "simulation.png"]
    if not args.no_animation:
        names.append("simulation.gif")
    _out_files(Path(args.out), names, args.force)
    result = simulate_plan(plan, dt=args.dt, horizon=args.horizon)
    with _writing_into(Path(args.out)):
        written = write_simulation_outputs(result, Path(args.out),
                                           animation=not args.no_animation)
    m = result.metrics()
    print(f"simulated {m['n_robots']} robots: task time {m['task_time_s']:.1f} s, filling "
          f"coverage {m['filling_coverage']:.4f} (1 cm), tracking error p95 "
          f"{1000 * m['tracking_error_p95_m']:.2f} mm, failed solves {m['failed_solves']}")
    print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from doublecover.bench import run_bench

    return run_bench(args)


# ----------------------------------------------------------------- parser

def build_parser() -> argparse.ArgumentParser:
    from doublecover.routing import planner_names

    p = _Parser(prog="doublecover",
                description="Multi-robot double coverage planning (HCMR): sense a whole "
                            "workspace and service every crack in it.")
    p.add_argument("--version", action="version", version="doublecover 0.1.0")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common_plan(sp: argparse.ArgumentParser, default_out: str | None) -> None:
        sp.add_argument("--robots", "-n", type=_positive_int, default=None,
                        help="number of robots N (default: 3, or the config's team.n_robots)")
        sp.add_argument("--planner", choices=planner_names(), default=_default_planner(),
                        help="planner (default: %(default)s)")
        sp.add_argument("--seed", type=_seed, default=0, help="random seed (default: 0)")
        sp.add_argument("--out", required=default_out is None, default=default_out,
                        help="output folder"
                        + (f" (default: {default_out})" if default_out else ""))
        sp.add_argument("--force", action="store_true", help="overwrite existing output files")

    sp = sub.add_parser("plan", help="plan a mission on a crack map or scenario file")
    sp.add_argument("map", help="crack map: .png/.jpg image, .mat skeleton, .geojson, "
                                "or a .yaml/.json scenario")
    sp.add_argument("--workspace", nargs=2, type=_finite_float, metavar=("L", "W"),
                    help="rectangular workspace size [m] (default: the paper's 4.7 x 4.5, "
                         "or the image size times --scale)")
    sp.add_argument("--scale", type=_finite_float, metavar="M_PER_PX",
                    help="image scale [m/px] (default: fit the image to the workspace)")
    sp.add_argument("--large-image", action="store_true",
                    help="accept PNG/JPG crack masks up to 1.6 G pixels (decoded once, "
                         "thinned in tiles; .npy masks are always read tile by tile)")
    sp.add_argument("--config", help="YAML/JSON file with 'robot' and 'team' sections")
    sp.add_argument("--obstacles", metavar="MASK",
                    help="obstacle mask for an image map: same pixel size and frame, "
                         "non-zero pixels are obstacles")
    sp.add_argument("--sweep-angle", type=_sweep_angle, default=None, metavar="DEG|auto",
                    help="direction of the sweep lanes [deg] (default: 0, lanes along y); "
                         "'auto': the best of 0, 90 deg and the site's and cracks' principal "
                         "directions, each ranked by a quick g-mscc plan")
    sp.add_argument("--regions", default="auto", metavar="auto|K",
                    help="cut the site into K regions of balanced work, planned in parallel "
                         "and joined (default: auto, one region per 1,600 s of nominal work "
                         "on sites of up to ~50 paper tiles' work, per 800 s on larger ones, "
                         "and none below three regions' worth)")
    sp.add_argument("--region-work", type=float, default=None, metavar="SECONDS",
                    help="nominal work per region of --regions auto [s] (default: "
                         "1,600 s below 40,000 s of site work, else 800 s, about one "
                         "paper-sized tile)")
    sp.add_argument("--jobs", type=_positive_int, default=None, metavar="J",
                    help="local worker processes for the regions (default: every core)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="plan the regions on this Dask distributed scheduler instead "
                         "(same plan as --jobs)")
    sp.add_argument("--no-deconflict", action="store_true",
                    help="keep the plan's timing: no waits that keep robots apart "
                         "(default: deconflict when N > 1)")
    common_plan(sp, None)
    sp.set_defaults(func=cmd_plan)

    sp = sub.add_parser("demo", help="plan the built-in demo map and write the four files")
    common_plan(sp, "doublecover-demo")
    sp.set_defaults(func=cmd_demo, robots=3)

    _add_tool_parsers(sub)

    from doublecover.bench import add_bench_parser

    add_bench_parser(sub)
    return p


def _add_tool_parsers(sub: Any) -> None:
    """The subcommands that read or write one file: generate, show, report, simulate."""
    sp = sub.add_parser("generate", help="generate a synthetic crack map")
    sp.add_argument("--density", type=_finite_float, default=80.0,
                    help="density label as in the dataset, 35..100 (default: 80)")
    sp.add_argument("--distribution", choices=("uniform", "gaussian"), default="uniform")
    sp.add_argument("--seed", type=_seed, default=0)
    sp.add_argument("--workspace", nargs=2, type=_finite_float, metavar=("L", "W"))
    sp.add_argument("--obstacles", type=_positive_int, default=0, metavar="K",
                    help="also place K obstacles (a site with holes; uniform cracks)")
    sp.add_argument("--out", required=True, help="output file (.geojson or .yaml scenario)")
    sp.add_argument("--force", action="store_true")
    sp.set_defaults(func=cmd_generate)

    sp = sub.add_parser("show", help="draw a plan.json and print its summary")
    sp.add_argument("plan")
    sp.add_argument("--out", help="PNG path (default: next to the plan)")
    sp.add_argument("--force", action="store_true")
    sp.set_defaults(func=cmd_show)

    sp = sub.add_parser("report", help="write a self-contained HTML report of a plan.json")
    sp.add_argument("plan", help="plan.json (metrics.json, schedule.csv and plan.geojson "
                                 "beside it are used when present)")
    sp.add_argument("--out", help="HTML file (default: report.html beside the plan)")
    sp.add_argument("--force", action="store_true", help="overwrite an existing report")
    sp.set_defaults(func=cmd_report)

    sp = sub.add_parser("simulate", help="closed-loop MPC simulation of a plan")
    sp.add_argument("plan")
    sp.add_argument("--out", required=True)
    sp.add_argument("--dt", type=_finite_float, default=0.01, help="control step [s]")
    sp.add_argument("--horizon", type=_positive_int, default=20, help="MPC horizon H")
    sp.add_argument("--no-animation", action="store_true", help="skip the GIF")
    sp.add_argument("--force", action="store_true")
    sp.set_defaults(func=cmd_simulate)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Print each distinct :class:`ObstacleWarning` once, as one line on stderr."""
    import warnings

    from doublecover.errors import ObstacleWarning

    seen: set[str] = set()
    original = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        if not issubclass(category, ObstacleWarning):
            original(message, category, filename, lineno, file, line)
            return
        text = str(message)
        if text not in seen:
            seen.add(text)
            print(f"doublecover: warning: {text}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", ObstacleWarning)
        warnings.showwarning = show
        yield


def _default_planner() -> str:
    from doublecover.routing import planner_names

    return "hcmr" if "hcmr" in planner_names() else "g-mscc"


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    import matplotlib

    # Pictures are written to files: the same output with or without a display.
    matplotlib.use("Agg")
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "robots", None) is not None and args.robots < 1:
        print(f"doublecover: error: the team needs at least one robot, got N = {args.robots}",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        with _one_line_warnings():
            return int(args.func(args))
    except DoubleCoverError as exc:
        print(f"doublecover: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("doublecover: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence against tracebacks
        if os.environ.get("DOUBLECOVER_DEBUG"):
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"doublecover: internal error: {type(exc).__name__}: {msg} "
              "(set DOUBLECOVER_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
