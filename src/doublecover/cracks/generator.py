"""Synthetic crack networks calibrated on the shared real maps (DESIGN stage 1).

Model
-----
A map is a set of *primary* cracks, each a smooth random walk from a seed,
plus *children* that branch off an existing crack at one of its vertices at
30-75 degrees.  Independent cracks cross freely.  Each walk advances in steps
of ``h = 1 cm``; its curvature is ``0.9 kappa_max tanh(z)`` with ``z`` an
AR(1) process (correlation length 10 cm), so the turning angle per step never
exceeds ``0.9 kappa_max h`` and the discrete (circumscribed-circle)
curvature stays below ``kappa_max``.  Seeds are uniform over the workspace or
Gaussian around its centre with standard deviation ``sigma`` times the
workspace size; walks stop at the workspace inset by a margin of
``min(5 cm, 2 % of its smaller side)``.  Cracks are generated until the total
length reaches the calibrated target for ``density``, the last one cut to hit
it exactly: the total length is therefore a strictly increasing function of
``density`` (piecewise linear through the table below, proportional to
density below 35, linear beyond 100), and it scales with the workspace's
linear size ``sqrt(area / (4.7 * 4.5))``.

Calibration (measured on the 80 shared maps)
-------------------------------------------
Each real map loaded with :func:`doublecover.cracks.io.load_crack_map` (the
3048 x 2896 px canvas fitted into the paper's 4.7 x 4.5 m site, 1.54 mm/px),
then :func:`doublecover.cracks.build_crack_graph` with ``a = 6.9 cm``.
Means per density label; uniform = 4 PNG samples, gaussian = 6 ``.mat`` maps
(sigma 5/10/20, two sets).  L: total crack length [m], C: connected
components, B: branches of G_c, J: junctions (degree >= 3), E: free ends.

======= ====== ==== ==== ==== ==== ====== ==== ==== ==== ====
density U: L    C    B    J    E    G: L    C    B    J    E
======= ====== ==== ==== ==== ==== ====== ==== ==== ==== ====
35       0.75  1.0  1.0  0.0  2.0   0.58  1.0  1.0  0.0  2.0
45       2.12  1.0  1.0  0.0  2.0   2.97  1.7  2.7  0.3  4.0
50       4.45  1.5  6.0  2.0  5.5   3.53  2.2  5.2  1.5  5.5
65       6.66  2.2  7.5  2.5  7.2   5.09  1.7 13.7  5.7  7.7
80      10.08  4.0 10.5  3.0 11.5   7.13  1.7 26.5 12.3 10.7
90      12.23  5.5 12.0  3.0 14.5   7.63  2.2 37.2 18.7 11.0
95      13.75  6.8 13.0  3.0 16.8   8.35  2.3 38.3 19.0 12.7
100     14.97  7.8 14.5  3.2 19.0   8.90  1.5 45.8 22.3 14.5
======= ====== ==== ==== ==== ==== ====== ==== ==== ==== ====

Spread of crack points (std / workspace side): uniform maps 0.23 (a uniform
distribution gives 0.29); gaussian maps 0.065 (s5), 0.072 (s10), 0.093 (s20)
for densities >= 65.  The generator's seed sigma for those labels is
:data:`DATASET_SIGMA` (seed spread is smaller than point spread because each
crack extends ~1 m from its seed).  The number of primary cracks per label
(:data:`PRIMARY_CRACKS`) follows the free-end counts E (a primary crack has
two free ends, a child one); children are rare (:data:`CHILD_RATE`), as the
junctions of the real maps come mostly from crossings.

Achieved (6 seeds, same pipeline): uniform 100: L 14.97, C 7.7, J 6.5,
E 23.8, spread 0.21; uniform 65: C 4.0, J 1.0, E 9.2; gaussian 100 (sigma
label 10): L 8.90, C 2.5, J 13.7, E 16.8, spread 0.11; gaussian 65: J 4.8,
E 9.8.  Lengths match exactly; ends within 1.3x; the Gaussian maps' dense
centre (22 junctions at 100) is under-reproduced (~14) and their spread is
wider (0.11 vs 0.07): the real Gaussian cracks are curlier and more tightly
packed than a bounded-curvature walk of the same length.  Real cracks also
bend more sharply: at the scale of ``a`` their curvature reaches 10-15 1/m
(``build_crack_graph`` flags 5-7 branches per uniform 100 map), while the
generator stays below ``kappa_max`` by construction.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Polygon

from doublecover.errors import InvalidScenarioError
from doublecover.scenario import (
    MAX_CRACK_RADII,
    MAX_SITE_FOOTPRINTS,
    PAPER_WORKSPACE,
    CrackNetwork,
    RobotParams,
    Scenario,
    TeamParams,
)

__all__ = ["generate_crack_network", "target_length", "demo_scenario", "DATASET_SIGMA",
           "CALIBRATION"]

_DENSITIES = np.array([35.0, 45.0, 50.0, 65.0, 80.0, 90.0, 95.0, 100.0])

#: Calibrated total crack length [m] on the 4.7 x 4.5 m site, per label.
CALIBRATION = {
    "uniform": np.array([0.75, 2.12, 4.45, 6.66, 10.08, 12.23, 13.75, 14.97]),
    "gaussian": np.array([0.58, 2.97, 3.53, 5.09, 7.13, 7.63, 8.35, 8.90]),
}
#: Primary (independent) cracks per label.
PRIMARY_CRACKS = {
    "uniform": np.array([1.0, 1.0, 2.0, 3.0, 5.0, 6.0, 7.0, 8.0]),
    "gaussian": np.array([1.0, 2.0, 2.5, 3.5, 5.0, 5.5, 6.0, 7.0]),
}
#: Expected children per primary crack.
CHILD_RATE = {"uniform": 0.2, "gaussian": 0.5}
#: Curvature process per distribution: (correlation length [m], tanh gain).
CURL = {"uniform": (0.03, 0.4), "gaussian": (0.10, 0.8)}
#: Seed standard deviation (fraction of the workspace size) matching the
#: dataset's sigma labels s5, s10, s20.
DATASET_SIGMA = {5: 0.005, 10: 0.015, 20: 0.035}

_STEP = 0.01
_PAPER_AREA = PAPER_WORKSPACE[0] * PAPER_WORKSPACE[1]


def _interp_table(density: float, table: np.ndarray) -> float:
    if density <= _DENSITIES[0]:
        return float(table[0] * density / _DENSITIES[0])
    if density >= _DENSITIES[-1]:
        slope = (table[-1] - table[-2]) / (_DENSITIES[-1] - _DENSITIES[-2])
        return float(table[-1] + slope * (density - _DENSITIES[-1]))
    return float(np.interp(density, _DENSITIES, table))


def target_length(workspace: Polygon, density: float, distribution: str) -> float:
    """Total crack length [m] the generator produces for ``density`` in ``workspace``."""
    return _interp_table(density, CALIBRATION[distribution]) * math.sqrt(
        workspace.area / _PAPER_AREA)


def generate_crack_network(
    workspace: Polygon,
    *,
    density: float,
    distribution: Literal["uniform", "gaussian"],
    rng: np.random.Generator | int | None,
    sigma: float | None = None,
    kappa_max: float = 8.0,
) -> CrackNetwork:
    """A random crack network statistically like the shared real maps.

    Parameters
    ----------
    workspace : shapely.Polygon
        Where the cracks live [m]; every crack point stays inside it, inset
        by a small margin.
    density : float
        The dataset's density label (35 ... 100; any positive value works and
        the total length grows with it).
    distribution : {"uniform", "gaussian"}
        Seeds uniform over the workspace, or Gaussian around its centre.
    rng : numpy Generator, int or None
        Randomness; the same seed gives the same network.
    sigma : float, optional
        Seed standard deviation for ``"gaussian"`` as a fraction of the
        workspace's bounding-box size; default ``DATASET_SIGMA[10]``.
    kappa_max : float
        Bound on the discrete curvature of every crack [1/m].

    Returns
    -------
    CrackNetwork

    Raises
    ------
    InvalidScenarioError
        Bad parameters; a workspace or a total length beyond what the planner
        accepts for the paper's robot
        (:data:`~doublecover.scenario.MAX_SITE_FOOTPRINTS`,
        :data:`~doublecover.scenario.MAX_CRACK_RADII`), checked before any
        walk; or no crack fitting in the workspace.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> net = generate_crack_network(box(0, 0, 4.7, 4.5), density=80,
    ...                              distribution="uniform", rng=1)
    >>> round(net.length, 2)
    10.08
    """
    sigma = _checked_settings(workspace, density=density, distribution=distribution,
                              sigma=sigma, kappa_max=kappa_max)
    minx, miny, maxx, maxy = workspace.bounds
    size_text = f"{maxx - minx:.4g} m x {maxy - miny:.4g} m"
    total = target_length(workspace, density, distribution)
    _check_generated_size(workspace, total, density, size_text)
    gen = np.random.default_rng(rng)
    inner, margin = _inner_workspace(workspace, size_text)
    n_primary = max(1, int(round(_interp_table(max(density, 35.0),
                                               PRIMARY_CRACKS[distribution]))))
    seed = _seeder(gen, inner, workspace.bounds, distribution=distribution, sigma=sigma)
    cracks = _grow_cracks(gen, seed, inner, total=total, n_primary=n_primary,
                          kappa_b=0.9 * kappa_max, distribution=distribution)
    if not cracks:
        raise InvalidScenarioError(
            f"no crack fits: density {density:g} asks for {total:.3g} m of cracks on the "
            f"{size_text} workspace, and a generated crack needs at least {2 * _STEP:g} m "
            f"inside it, {margin:.3g} m from its edge")
    return CrackNetwork(tuple(cracks))


def _checked_settings(workspace: Polygon, *, density: float, distribution: str,
                      sigma: float | None, kappa_max: float) -> float:
    """Refuse bad generator settings; the seed sigma to use (its default filled in)."""
    if distribution not in CALIBRATION:
        raise InvalidScenarioError(
            f"distribution must be 'uniform' or 'gaussian', got {distribution!r}")
    if not (isinstance(density, (int, float)) and math.isfinite(density) and density > 0):
        raise InvalidScenarioError(f"density must be a positive number, got {density!r}")
    if not (math.isfinite(kappa_max) and kappa_max > 0):
        raise InvalidScenarioError(f"kappa_max must be positive, got {kappa_max}")
    if not isinstance(workspace, Polygon) or workspace.is_empty or workspace.area <= 0:
        raise InvalidScenarioError("the workspace must be a polygon with positive area")
    if sigma is None:
        sigma = DATASET_SIGMA[10]
    if not (math.isfinite(sigma) and sigma > 0):
        raise InvalidScenarioError(f"sigma must be a positive fraction, got {sigma}")
    return sigma


def _inner_workspace(workspace: Polygon, size_text: str) -> tuple[Polygon, float]:
    """The workspace inset by the walks' margin (prepared), and that margin [m]."""
    minx, miny, maxx, maxy = workspace.bounds
    margin = min(0.05, 0.02 * min(maxx - minx, maxy - miny))
    inner = workspace.buffer(-margin)
    if inner.is_empty:
        raise InvalidScenarioError(f"the workspace ({size_text}) is too small for generated cracks")
    shapely.prepare(inner)
    return inner, margin


def _seeder(gen: np.random.Generator, inner: Polygon,
            bounds: tuple[float, float, float, float], *, distribution: str,
            sigma: float) -> Callable[[], np.ndarray]:
    """Draws of crack seeds inside ``inner``: uniform over ``bounds`` or Gaussian."""
    minx, miny, maxx, maxy = bounds
    centre = np.array([(minx + maxx) / 2, (miny + maxy) / 2])
    if distribution != "uniform" and not shapely.contains_xy(inner, centre[0], centre[1]):
        # An L- or U-shaped site: the middle of its bounds lies outside (in the notch),
        # where a narrow Gaussian places no seed; centre it at the nearest point of
        # the site instead (a rectangle's centre is inside: the paper's maps unchanged).
        near = shapely.ops.nearest_points(inner, shapely.Point(centre))[0]
        centre = np.array([near.x, near.y])
    size = np.array([maxx - minx, maxy - miny])

    def seed() -> np.ndarray:
        for _ in range(1000):
            if distribution == "uniform":
                p = gen.uniform((minx, miny), (maxx, maxy))
            else:
                p = centre + gen.normal(size=2) * sigma * size
            if shapely.contains_xy(inner, p[0], p[1]):
                return p
        raise InvalidScenarioError("could not place a crack seed inside the workspace")

    return seed


def _grow_cracks(gen: np.random.Generator, seed: Callable[[], np.ndarray], inner: Polygon, *,
                 total: float, n_primary: int, kappa_b: float,
                 distribution: str) -> list[np.ndarray]:
    """Primary cracks and their children until their total length reaches ``total`` [m]."""
    mean_len = total / (n_primary * (1.0 + 0.4 * CHILD_RATE[distribution]))
    cracks: list[np.ndarray] = []
    done = 0.0
    attempts = 0
    while done < total - 1e-12 and attempts < 100 * n_primary:
        attempts += 1
        length = min(mean_len * float(gen.lognormal(0.0, 0.35)), total - done)
        walk = _walk(seed(), float(gen.uniform(0, 2 * np.pi)), length, kappa_b, gen, inner,
                     CURL[distribution])
        if walk is None:
            continue
        cracks.append(walk)
        done += _length(walk)
        children, done = _children(walk, gen, inner, done=done, total=total, kappa_b=kappa_b,
                                   distribution=distribution)
        cracks += children
    return cracks


def _children(walk: np.ndarray, gen: np.random.Generator, inner: Polygon, *, done: float,
              total: float, kappa_b: float,
              distribution: str) -> tuple[list[np.ndarray], float]:
    """Cracks branching off ``walk`` at 30-75 degrees, and the total length ``done`` after them."""
    children: list[np.ndarray] = []
    for _ in range(int(gen.poisson(CHILD_RATE[distribution]))):
        if done >= total - 1e-12 or len(walk) < 10:
            break
        k = int(gen.integers(len(walk) // 10, len(walk) - len(walk) // 10))
        k = min(max(k, 1), len(walk) - 2)
        d = walk[k + 1] - walk[k - 1]
        heading = math.atan2(d[1], d[0]) + gen.choice([-1.0, 1.0]) * math.radians(
            float(gen.uniform(30.0, 75.0)))
        c_len = min(_length(walk) * float(gen.uniform(0.2, 0.6)), total - done)
        child = _walk(walk[k].copy(), heading, c_len, kappa_b, gen, inner, CURL[distribution])
        if child is not None:
            children.append(child)
            done += _length(child)
    return children, done


def _check_generated_size(workspace: Polygon, total: float, density: float,
                          size_text: str) -> None:
    """Refuse maps the planner would refuse for the paper's robot, before walking."""
    robot = RobotParams()
    if workspace.area / robot.r ** 2 > MAX_SITE_FOOTPRINTS:
        raise InvalidScenarioError(
            f"the workspace ({size_text}) is larger than the planner's limit of "
            f"{MAX_SITE_FOOTPRINTS:,} sensing footprints r^2 (r = {robot.r} m)")
    if total / robot.a > MAX_CRACK_RADII:
        raise InvalidScenarioError(
            f"density {density:g} asks for {total:.4g} m of cracks on the {size_text} "
            f"workspace, more than the planner's limit of {MAX_CRACK_RADII * robot.a:.4g} m "
            f"({MAX_CRACK_RADII:,} filling radii a = {robot.a} m)")


def _length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _walk(start: np.ndarray, heading: float, length: float, kappa_b: float,
          gen: np.random.Generator, inner: Polygon,
          curl: tuple[float, float]) -> np.ndarray | None:
    """A smooth bounded-curvature walk of ``length`` [m] from ``start``, cut at ``inner``."""
    n = max(1, int(math.ceil(length / _STEP)))
    steps = np.full(n, _STEP)
    steps[-1] = length - _STEP * (n - 1)
    rho = math.exp(-_STEP / curl[0])
    noise = gen.normal(size=n) * math.sqrt(1 - rho * rho)
    z = np.empty(n)
    z_prev = float(gen.normal())
    for i in range(n):  # AR(1); n is a few hundred
        z_prev = rho * z_prev + noise[i]
        z[i] = z_prev
    kappa = kappa_b * np.tanh(curl[1] * z)
    # Turning happens between steps: the first step keeps the seed heading.
    # The bound uses the shorter adjacent step so that the last, shorter step
    # does not raise the discrete curvature.
    turn = np.concatenate(([0.0], kappa[1:] * np.minimum(steps[1:], steps[:-1])))
    theta = heading + np.cumsum(turn)
    xy = start + np.concatenate(([[0.0, 0.0]], np.cumsum(
        np.column_stack((steps * np.cos(theta), steps * np.sin(theta))), axis=0)))
    inside = shapely.contains_xy(inner, xy[:, 0], xy[:, 1])
    first_out = int(np.argmin(inside)) if not inside.all() else len(xy)
    if first_out < 3:
        return None
    return xy[:first_out]


def demo_scenario(*, seed: int = 7, n_robots: int = 3) -> Scenario:
    """The built-in demo: a generated density-80 uniform map on the paper's site.

    Examples
    --------
    >>> sc = demo_scenario(seed=1)
    >>> sc.name, sc.team.n_robots
    ('demo-u80-seed1', 3)
    """
    ws = Scenario.rectangle(*PAPER_WORKSPACE)
    cracks = generate_crack_network(ws, density=80, distribution="uniform", rng=seed)
    return Scenario(workspace=ws, cracks=cracks, team=TeamParams(n_robots=n_robots),
                    name=f"demo-u80-seed{seed}")
