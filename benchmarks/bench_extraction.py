"""Crack extraction: time and peak memory on U100 and on a 20,000 x 20,000 px mask.

Every figure comes from a fresh worker process (``python -c``), so peak RSS
(``ru_maxrss``) is that of one extraction:

- U100 (``myCrack8_100_1.png``, the paper's site): the median of ``--repeats``
  warm extractions, and the whole U100 N = 3 plan (hcmr, and lawnmower for
  comparison) with its time per stage;
- a synthetic 20,000 x 20,000 px mask (a mosaic of U100-like generated
  tiles at the shared maps' scale and stroke width, seeded), written once
  as a ``.npy`` file (read as a memmap, thinned tile by tile) and as a 1-bit
  PNG (decoded once with ``large_image=True``); with ``--check-untiled`` the
  tiled result is compared with whole-mask thinning.

    python benchmarks/bench_extraction.py [--repeats 7] [--side 20000] [--check-untiled]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from doublecover.bench.suites import machine_line

_MEASURE = textwrap.dedent("""
    import json, resource, statistics, sys, time
    from pathlib import Path
    import numpy as np
    from doublecover.cracks.io import load_crack_map
    path, repeats, kwargs = Path(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
    if kwargs.pop("npy_whole", False):
        from doublecover.cracks.raster import MAX_LARGE_IMAGE_PIXELS, raster_to_network
        mask = np.load(path, mmap_mode="r")
        run = lambda: raster_to_network(np.array(mask), scale=kwargs["scale"],
                                        max_pixels=MAX_LARGE_IMAGE_PIXELS, tile=max(mask.shape))
    else:
        run = lambda: load_crack_map(path, **kwargs)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        net, ws = run()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    digest = [len(net.polylines), sum(len(p) for p in net.polylines), net.length]
    print(json.dumps({"wall": statistics.median(wall), "cpu": statistics.median(cpu),
                      "first_wall": wall[0], "rss_gib": rss, "net": digest}))
""")

_PLAN = textwrap.dedent("""
    import json, sys, time
    from doublecover.cli import load_scenario
    from doublecover.pipeline import plan
    path, planner = sys.argv[1], sys.argv[2]
    for warm in (True, False):
        t0 = time.perf_counter()
        sc, timings = load_scenario(path, n_robots=3, workspace=None, scale=None, config=None,
                                    sweep_angle=None)
        result = plan(sc, planner=planner, seed=0, extra_timings=timings)
        total = time.perf_counter() - t0
    m = result.metrics
    print(json.dumps({"total": total, "planning_time_s": m["planning_time_s"],
                      "by_stage": m.get("planning_time_by_stage", {}),
                      "path_m": m["total_path_length_m"]}))
""")


def _worker(script: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True,
                         check=False)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def big_mask(path: Path, side: int, seed: int = 0) -> tuple[int, float]:
    """Write a ``side`` x ``side`` px .npy mask: a mosaic of U100-like tiles.

    Each 4.7 m x 4.5 m tile holds a density-100 uniform network from the
    project's generator (seed ``seed + tile``), drawn at the shared maps'
    scale (4.7 m / 3,048 px) with their 5 px strokes.  Returns the number of
    cracks and the scale [m/px].
    """
    import numpy as np

    from doublecover.cracks.generator import generate_crack_network
    from doublecover.cracks.rasterize import draw_crack_mask
    from doublecover.scenario import Scenario

    scale = 4.7 / 3048
    mask = np.lib.format.open_memmap(path, mode="w+", dtype=np.bool_, shape=(side, side))
    tile = Scenario.rectangle(4.7, 4.5)
    nx, ny = int(np.ceil(side * scale / 4.7)), int(np.ceil(side * scale / 4.5))
    n = 0
    for k in range(nx * ny):
        net = generate_crack_network(tile, density=100, distribution="uniform", rng=seed + k)
        off = np.array([(k % nx) * 4.7, (k // nx) * 4.5])
        lines = [np.column_stack((side - (p[:, 1] + off[1]) / scale - 0.5,
                                  (p[:, 0] + off[0]) / scale - 0.5)) for p in net.polylines]
        draw_crack_mask(lines, (side, side), radius=2, out=mask)
        n += len(lines)
    mask.flush()
    del mask
    return n, scale


def _write_png(npy: Path, png: Path) -> None:
    script = ("import sys, numpy as np; from PIL import Image\n"
              "m = np.load(sys.argv[1], mmap_mode='r')\n"
              "Image.MAX_IMAGE_PIXELS = None\n"
              "Image.fromarray(~np.asarray(m)).save(sys.argv[2])\n")
    subprocess.run([sys.executable, "-c", script, str(npy), str(png)], check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--side", type=int, default=20_000)
    ap.add_argument("--check-untiled", action="store_true")
    ap.add_argument("--workdir", type=Path, default=None)
    args = ap.parse_args(argv)
    from doublecover.bench.data import crackmaps_dir

    print(machine_line())
    u100 = crackmaps_dir() / "uniform" / "myCrack8_100_1.png"
    r = _worker(_MEASURE, str(u100), str(args.repeats), "{}")
    print(f"U100 extraction: median {r['wall']:.3f} s wall, {r['cpu']:.3f} s CPU over "
          f"{args.repeats} runs (first {r['first_wall']:.3f} s); peak RSS {r['rss_gib']:.2f} GiB; "
          f"{r['net'][0]} polylines, {r['net'][2]:.4f} m")
    for planner in ("hcmr", "lawnmower"):
        p = _worker(_PLAN, str(u100), planner)
        stages = ", ".join(f"{k} {v:.3f}" for k, v in p["by_stage"].items())
        print(f"U100 N=3 {planner}: load + plan {p['total']:.3f} s (planning_time_s "
              f"{p['planning_time_s']:.3f}; {stages}); path {p['path_m']:.2f} m")
    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        npy = Path(tmp) / f"mask{args.side}.npy"
        n, scale = big_mask(npy, args.side)
        print(f"{args.side} x {args.side} px mask: a mosaic of U100-like tiles, {n} cracks, "
              f"5 px strokes, {scale * 1000:.2f} mm/px")
        kw = {"scale": scale}
        big = _worker(_MEASURE, str(npy), "1", json.dumps(kw))
        from doublecover.cracks.tiles import TILE, TILE_FROM_PIXELS, TILE_MARGIN

        how = (f"tiles of {TILE} px + {TILE_MARGIN} px margin" if args.side ** 2 > TILE_FROM_PIXELS
               else "whole (below the tiling threshold)")
        print(f"  .npy memmap, {how}: {big['wall']:.1f} s wall, {big['cpu']:.1f} s CPU, peak RSS "
              f"{big['rss_gib']:.2f} GiB; {big['net'][0]} polylines, {big['net'][2]:.3f} m")
        png = Path(tmp) / f"mask{args.side}.png"
        _write_png(npy, png)
        pbig = _worker(_MEASURE, str(png), "1", json.dumps({**kw, "large_image": True}))
        print(f"  1-bit PNG, decoded once: {pbig['wall']:.1f} s wall, peak RSS "
              f"{pbig['rss_gib']:.2f} GiB; same network as the .npy: "
              f"{pbig['net'] == big['net']}")
        if args.check_untiled:
            whole = _worker(_MEASURE, str(npy), "1", json.dumps({**kw, "npy_whole": True}))
            print(f"  whole-mask thinning in memory (untiled): {whole['wall']:.1f} s wall, "
                  f"peak RSS {whole['rss_gib']:.2f} GiB; same network as tiled: "
                  f"{whole['net'] == big['net']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
