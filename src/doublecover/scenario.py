"""Stage 1, the scenario: workspace, crack network, robot team and parameters.

Values are frozen dataclasses validated in ``__post_init__``; build them
directly, through ``from_dict`` or from YAML/JSON files with
:func:`load_config`.  Crack maps (images, ``.mat`` skeletons, GeoJSON, the
generator) are read by :mod:`doublecover.cracks`.

All units are SI: metres, seconds, radians.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, MultiPolygon, Polygon, box

from doublecover.depots import check_depots
from doublecover.depots import fmt_xy as _fmt_xy
from doublecover.errors import InvalidScenarioError, ObstacleWarning
from doublecover.params import MAX_ROBOTS as MAX_ROBOTS  # re-exported: a size limit
from doublecover.params import RobotParams, TeamParams
from doublecover.sites import (
    check_obstacles,
    clip_cracks,
    crack_clip_zone,
    inflation_width,
    site_geometry,
)

#: The paper's workspace (indoor test site), metres.
PAPER_WORKSPACE = (4.7, 4.5)

# ---------------------------------------------------------------- size limits
# Inputs beyond these are refused at once with a one-line error instead of
# being planned for hours or until memory runs out.  Work is counted in the
# units that the planner's cost grows with: the site in sensing footprints
# (area / r^2), the cracks in filling radii (length / a), raster maps in
# pixels.  The shared maps and the scaling sweep (up to 25x the paper's site)
# stay far below every limit.

#: Largest site in sensing footprints, ``area(W) / r**2``: about 2,600x the
#: paper's site (380 footprints), a 236 m x 236 m square for the paper's r.
MAX_SITE_FOOTPRINTS = 1_000_000
#: Largest total crack length in filling radii, ``length / a``: about 2,300x the
#: densest shared map (U100: 15 m, 217 radii), 34.5 km for the paper's a; the
#: 1,000x mosaic of ``doublecover.regions`` (15 km) fits.
MAX_CRACK_RADII = 500_000
#: Largest raster crack map [pixels], about 12,200 x 12,200 (Pillow warns from
#: 89 M pixels and refuses from 179 M; this limit replaces its guess).
MAX_IMAGE_PIXELS = 150_000_000
#: Largest share of crack pixels in a raster map: the shared maps have 0.02-0.5 %.
MAX_CRACK_FRACTION = 0.25
#: Most connected crack-pixel components a raster map may have per image side
#: (``sqrt(H W)`` px), at least :data:`MIN_COMPONENT_LIMIT`: the shared maps
#: have 1-8 on ~3,000 px, a noise image thousands.
MAX_COMPONENTS_PER_SIDE = 2.0
MIN_COMPONENT_LIMIT = 100
#: Largest skeleton length of a raster map, in image sides ``sqrt(H W)``: the
#: shared maps' skeletons are 1-3 sides long, a noise image's 50 to 700.
MAX_SKELETON_SIDES = 50.0


@dataclass(frozen=True)
class CrackNetwork:
    """A set of crack polylines in world coordinates.

    Attributes
    ----------
    polylines : tuple of (K, 2) float arrays [m]
        Each crack as an ordered polyline, K >= 2.  Polylines may cross and
        branch off one another; :func:`doublecover.cracks.build_crack_graph`
        nodes them at junctions.

    Examples
    --------
    >>> net = CrackNetwork.from_lists([[(0, 0), (1, 0)], [(0.5, -0.5), (0.5, 0.5)]])
    >>> round(net.length, 3)
    2.0
    """

    polylines: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        checked = []
        for i, pl in enumerate(self.polylines):
            xy = np.asarray(pl, dtype=float)
            if xy.ndim != 2 or xy.shape[1] != 2:
                raise InvalidScenarioError(
                    f"crack {i} must be a (K, 2) array of points, got shape {xy.shape}")
            if not np.all(np.isfinite(xy)):
                bad = xy[~np.all(np.isfinite(xy), axis=1)][0]
                raise InvalidScenarioError(f"crack {i} has a non-finite coordinate {tuple(bad)}")
            # Repeated consecutive points carry no geometry; drop them.
            keep = np.ones(len(xy), dtype=bool)
            keep[1:] = np.any(np.diff(xy, axis=0) != 0, axis=1)
            xy = xy[keep]
            if len(xy) < 2:
                raise InvalidScenarioError(f"crack {i} has fewer than two distinct points")
            xy.setflags(write=False)
            checked.append(xy)
        object.__setattr__(self, "polylines", tuple(checked))

    @classmethod
    def from_lists(cls, polylines: Sequence[Sequence[Sequence[float]]]) -> CrackNetwork:
        """Build from nested lists ``[[(x, y), ...], ...]`` [m]."""
        return cls(tuple(np.asarray(p, dtype=float) for p in polylines))

    @property
    def length(self) -> float:
        """Total crack length [m]."""
        return float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in self.polylines))

    def geometry(self) -> MultiLineString:
        """All cracks as one shapely MultiLineString."""
        return MultiLineString([LineString(p) for p in self.polylines])

    def transformed(self, matrix: np.ndarray, offset: np.ndarray | None = None) -> CrackNetwork:
        """Apply ``xy @ matrix.T + offset`` to every point (rotation, scaling, shift)."""
        off = np.zeros(2) if offset is None else np.asarray(offset, dtype=float)
        return CrackNetwork(tuple(p @ np.asarray(matrix).T + off for p in self.polylines))


@dataclass(frozen=True)
class Scenario:
    """A complete double-coverage problem.

    Attributes
    ----------
    workspace : shapely.Polygon
        The workspace W [m]; a rectangle ``[0, l] x [0, w]`` by default, but
        any simple polygon is accepted.
    cracks : CrackNetwork
        The linear features C to service, inside W.
    robot : RobotParams
        Parameters shared by every robot.
    team : TeamParams
        Team size and objective weight.
    start_poses : (N, 3) float array [m, m, rad] or None
        Optional start poses; robots then approach their sub-paths.  The
        older spelling of ``team.depots`` (one pose per robot, no return);
        give one or the other.
    sweep_angle : float
        Direction of the boustrophedon slice lines [rad]; 0 sweeps along x
        with lanes parallel to y.
    name : str
        A label used in reports.
    obstacles : tuple of shapely.Polygon
        Obstacles and no-go zones inside W [m] (may overlap each other and
        W's boundary: they are merged and clipped to W).  The robot centre
        keeps ``robot.centre_clearance`` from them; what must be sensed is
        W minus the obstacles (:mod:`doublecover.sites`).  Cracks are
        clipped where they come within that clearance (with an
        :class:`~doublecover.errors.ObstacleWarning`).
    """

    workspace: Polygon
    cracks: CrackNetwork
    robot: RobotParams = field(default_factory=RobotParams)
    team: TeamParams = field(default_factory=TeamParams)
    start_poses: np.ndarray | None = None
    sweep_angle: float = 0.0
    name: str = "scenario"
    obstacles: tuple[Polygon, ...] = ()

    def __post_init__(self) -> None:
        ws = self.workspace
        if not isinstance(ws, Polygon) or ws.is_empty:
            raise InvalidScenarioError("the workspace must be a non-empty polygon")
        if not np.all(np.isfinite(shapely.get_coordinates(ws))):
            raise InvalidScenarioError("the workspace has a non-finite coordinate")
        if not ws.is_valid or ws.area <= 0:
            raise InvalidScenarioError("the workspace polygon is invalid or has zero area")
        if not self.cracks.polylines:
            raise InvalidScenarioError("the crack map is empty: there is nothing to service")
        check_site_size(ws, self.robot)
        tol = 1e-9 * max(1.0, math.sqrt(ws.area))
        grown = ws.buffer(tol)
        for i, pl in enumerate(self.cracks.polylines):
            inside = shapely.contains_xy(grown, pl[:, 0], pl[:, 1])
            if not inside.all():
                raise InvalidScenarioError(
                    f"crack {i} leaves the workspace at {_fmt_xy(pl[~inside][0])}")
        self._set_site()
        check_crack_length(self.cracks, self.robot)
        self._check_poses(grown, tol)
        if not math.isfinite(self.sweep_angle):
            raise InvalidScenarioError("sweep_angle must be finite")

    def _check_poses(self, grown: Polygon, tol: float) -> None:
        """Depots and start poses: finite, of the team's size, in the free space."""
        if self.team.depots is not None:
            if self.start_poses is not None:
                raise InvalidScenarioError(
                    "give either start_poses or team.depots, not both (depots replace them)")
            depots = np.array(self.team.depots, dtype=float)
            shared = len(self.team.depots) == 1
            check_depots(depots, self.workspace, shared=shared)
            if self.obstacles:
                check_depots(depots, self.centre_space, shared=shared,
                             where="the free space (inside an obstacle or within the robot's "
                                   f"clearance of {self.robot.centre_clearance:.3f} m)")
        elif self.team.return_to_depot and self.start_poses is None:
            raise InvalidScenarioError(
                "team.return is true but the team has no depots: give team.depots")
        if self.start_poses is not None:
            sp = np.asarray(self.start_poses, dtype=float)
            if sp.shape != (self.team.n_robots, 3) or not np.all(np.isfinite(sp)):
                raise InvalidScenarioError(
                    f"start_poses must be a finite ({self.team.n_robots}, 3) array, "
                    f"got shape {sp.shape}")
            inside = shapely.contains_xy(grown, sp[:, 0], sp[:, 1])
            if not inside.all():
                k = int(np.argmin(inside))
                raise InvalidScenarioError(
                    f"start pose {k} at {_fmt_xy(sp[k, :2])} is outside the workspace")
            if self.obstacles:
                free = self.centre_space.buffer(tol)
                inside = shapely.contains_xy(free, sp[:, 0], sp[:, 1])
                if not inside.all():
                    k = int(np.argmin(inside))
                    raise InvalidScenarioError(
                        f"start pose {k} at {_fmt_xy(sp[k, :2])} is inside an obstacle or "
                        f"within the robot's clearance ({self.robot.centre_clearance:.3f} m)")
            object.__setattr__(self, "start_poses", sp)

    def depot_poses(self) -> np.ndarray | None:
        """Where each robot leaves from, (N, 3) [m, m, rad]: ``team.depots`` (a
        shared depot repeated) or the legacy ``start_poses``; None when neither is set."""
        poses = self.team.depot_poses()
        if poses is None and self.start_poses is not None:
            poses = np.array(self.start_poses, dtype=float)
        return poses

    @property
    def returns(self) -> bool:
        """Whether the robots drive back to their depots at the end (``team.return``)."""
        return self.team.return_to_depot

    def _set_site(self) -> None:
        """Merge and inflate the obstacles, clip the cracks (:mod:`doublecover.sites`)."""
        obstacles = tuple(self.obstacles)
        object.__setattr__(self, "obstacles", obstacles)
        merged = check_obstacles(self.workspace, obstacles)
        c = self.robot.centre_clearance
        site = site_geometry(self.workspace, merged, clearance=c, r=self.robot.r)
        object.__setattr__(self, "_site", site)
        if obstacles and inflation_width(c) >= self.robot.r:
            warnings.warn(
                f"the robot's clearance ({c:.3f} m) is not below its sensing radius r = "
                f"{self.robot.r} m: the obstacles' surroundings cannot all be sensed",
                ObstacleWarning, stacklevel=3)
        if obstacles:
            zone = crack_clip_zone(merged, c, self.robot.a)
            kept = clip_cracks(self.cracks.polylines, obstacles, zone, site.centre_space,
                               clearance=c)
            if kept is not self.cracks.polylines:
                object.__setattr__(self, "cracks", CrackNetwork(kept))

    @property
    def sensing_region(self) -> Polygon | MultiPolygon:
        """S = W minus the obstacles: what must be sensed (W without obstacles)."""
        return self._site.sensing  # type: ignore[attr-defined]

    @property
    def centre_space(self) -> Polygon:
        """F = W minus the inflated obstacles: where the robot centre may be."""
        return self._site.centre_space  # type: ignore[attr-defined]

    @property
    def inflated_obstacles(self) -> Polygon | MultiPolygon:
        """The merged obstacles inflated by the clearance (empty without obstacles)."""
        return self._site.inflated  # type: ignore[attr-defined]

    @staticmethod
    def rectangle(length: float, width: float) -> Polygon:
        """The workspace ``[0, length] x [0, width]`` [m]."""
        if not (math.isfinite(length) and math.isfinite(width)) or length <= 0 or width <= 0:
            raise InvalidScenarioError(f"workspace size must be positive, got {length} x {width}")
        return box(0.0, 0.0, float(length), float(width))

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (workspace exterior and holes, cracks, parameters)."""
        out: dict[str, Any] = {
            "name": self.name,
            "workspace": [list(map(float, c)) for c in self.workspace.exterior.coords],
            "cracks": [p.tolist() for p in self.cracks.polylines],
            "robot": dataclasses.asdict(self.robot),
            "team": self.team.to_dict(),
            "start_poses": None if self.start_poses is None else self.start_poses.tolist(),
            "sweep_angle": self.sweep_angle,
            "obstacles": [[list(map(float, c)) for c in ob.exterior.coords]
                          for ob in self.obstacles],
        }
        if self.workspace.interiors:  # only then: files of simple sites stay as they were
            out["workspace_holes"] = [[list(map(float, c)) for c in ring.coords]
                                      for ring in self.workspace.interiors]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Inverse of :meth:`to_dict`; also the schema of YAML/JSON scenario files.

        ``workspace`` is either ``[l, w]`` (a rectangle) or a list of
        ``[x, y]`` vertices; ``cracks`` is a list of polylines; the optional
        ``obstacles`` a list of polygons, each a list of ``[x, y]`` vertices;
        the optional ``workspace_holes`` the rings of holes in the workspace
        polygon itself (as :meth:`to_dict` writes a workspace with holes).
        """
        allowed = {"name", "workspace", "cracks", "robot", "team", "start_poses", "sweep_angle",
                   "obstacles", "workspace_holes"}
        unknown = set(data) - allowed
        if unknown:
            raise InvalidScenarioError(f"unknown scenario key(s): {', '.join(sorted(unknown))}")
        missing = [k for k in ("workspace", "cracks") if k not in data]
        if missing:
            raise InvalidScenarioError(
                f"the scenario has no {' and no '.join(repr(k) for k in missing)}: a scenario "
                "needs 'workspace' ([l, w] or [[x, y], ...]) and 'cracks' ([[[x, y], ...], ...])")
        return cls(
            workspace=_workspace_from(data["workspace"], data.get("workspace_holes")),
            cracks=_cracks_from(data["cracks"]),
            robot=RobotParams.from_dict(data.get("robot") or {}),
            team=TeamParams.from_dict(data.get("team") or {}),
            start_poses=_start_poses_from(data.get("start_poses")),
            sweep_angle=_number(data.get("sweep_angle", 0.0), "sweep_angle [rad]"),
            name=str(data.get("name", "scenario")),
            obstacles=_obstacles_from(data.get("obstacles")),
        )


def check_site_size(workspace: Polygon, robot: RobotParams) -> None:
    """Refuse a workspace of more than :data:`MAX_SITE_FOOTPRINTS` sensing footprints r^2.

    Raises
    ------
    InvalidScenarioError
        Naming the size, the limit and the robot radius it is measured with.
    """
    footprints = workspace.area / robot.r ** 2
    if footprints > MAX_SITE_FOOTPRINTS:
        minx, miny, maxx, maxy = workspace.bounds
        raise InvalidScenarioError(
            f"the workspace ({maxx - minx:.4g} m x {maxy - miny:.4g} m, {workspace.area:.4g} m^2) "
            f"is {footprints:.3g} sensing footprints r^2 (r = {robot.r} m), more than the limit "
            f"of {MAX_SITE_FOOTPRINTS:,}")


def check_crack_length(cracks: CrackNetwork, robot: RobotParams) -> None:
    """Refuse cracks longer in total than :data:`MAX_CRACK_RADII` filling radii a.

    Raises
    ------
    InvalidScenarioError
        Naming the length, the limit and the filling radius it is measured with.
    """
    radii = cracks.length / robot.a
    if radii > MAX_CRACK_RADII:
        raise InvalidScenarioError(
            f"the cracks are {cracks.length:.4g} m long, {radii:.3g} filling radii "
            f"(a = {robot.a} m), more than the limit of {MAX_CRACK_RADII:,}")


def _number(value: Any, what: str) -> float:
    """A finite float from a number (not a bool), else a one-line error naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidScenarioError(f"{what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InvalidScenarioError(f"{what} must be finite, got {value}")
    return float(value)


def _points(value: Any, what: str, width: int) -> np.ndarray:
    """A (K, width) float array from a list of ``width``-number rows, else a one-line error."""
    rows = value if isinstance(value, (list, tuple, np.ndarray)) else None
    if rows is None or not all(isinstance(r, (list, tuple, np.ndarray)) and len(r) == width
                               for r in rows):
        raise InvalidScenarioError(f"{what} must be a list of {width}-number rows")
    try:
        return np.array([[_number(v, what) for v in r] for r in rows], dtype=float
                        ).reshape(-1, width)
    except InvalidScenarioError:
        raise InvalidScenarioError(f"{what} must hold only finite numbers") from None


def _workspace_from(value: Any, holes: Any = None) -> Polygon:
    if (isinstance(value, (list, tuple)) and len(value) == 2
            and not any(isinstance(v, (list, tuple)) for v in value)):
        ws = Scenario.rectangle(_number(value[0], "workspace length"),
                                _number(value[1], "workspace width"))
    else:
        xy = _points(value, "workspace (a list of [x, y] vertices, or [length, width])", 2)
        if len(xy) < 3:
            raise InvalidScenarioError(
                f"the workspace polygon needs 3 or more vertices, got {len(xy)}")
        ws = Polygon(xy)
    rings = _rings_from(holes, "workspace_holes", "workspace hole")
    return Polygon(ws.exterior, [r.exterior for r in rings]) if rings else ws


def _cracks_from(value: Any) -> CrackNetwork:
    if not isinstance(value, (list, tuple)):
        raise InvalidScenarioError(
            f"'cracks' must be a list of polylines [[x, y], ...], got {type(value).__name__}")
    return CrackNetwork(tuple(_points(p, f"crack {i}", 2) for i, p in enumerate(value)))


def _obstacles_from(value: Any) -> tuple[Polygon, ...]:
    return _rings_from(value, "obstacles", "obstacle")


def _rings_from(value: Any, key: str, what: str) -> tuple[Polygon, ...]:
    """Polygons from a list of rings ``[[x, y], ...]`` under ``key`` (None: none)."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise InvalidScenarioError(
            f"'{key}' must be a list of polygons [[x, y], ...], got {type(value).__name__}")
    out = []
    for i, ring in enumerate(value):
        xy = _points(ring, f"{what} {i} (a list of [x, y] vertices)", 2)
        if len(xy) < 3:
            raise InvalidScenarioError(f"{what} {i} needs 3 or more vertices, got {len(xy)}")
        out.append(Polygon(xy))
    return tuple(out)


def _start_poses_from(value: Any) -> np.ndarray | None:
    if value is None:
        return None
    return _points(value, "start_poses (one [x, y, heading] row per robot)", 3)


@functools.cache
def _yaml_loader() -> type:
    """``yaml.SafeLoader`` that also reads ``1e-9`` / ``2E5`` as floats (YAML 1.2).

    YAML 1.1, which PyYAML implements, needs a dot in a float, so
    ``kappa_max: 1e-9`` would arrive as the string ``'1e-9'``.
    """
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"))
    return Loader


def read_mapping_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML or JSON file holding a mapping, with one-line errors.

    YAML numbers in exponent notation without a dot (``1e-9``) are floats.
    """
    import yaml

    p = Path(path)
    kind = "JSON" if p.suffix.lower() == ".json" else "YAML"
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InvalidScenarioError(f"{p} is not a UTF-8 text file") from None
    except OSError as exc:
        raise InvalidScenarioError(f"cannot read {p}: {exc.strerror or exc}") from None
    try:
        data = json.loads(text) if kind == "JSON" else yaml.load(text, Loader=_yaml_loader())
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidScenarioError(f"{p} is not valid {kind}: {first}") from None
    except RecursionError:
        raise InvalidScenarioError(f"{p} is nested too deeply to read as {kind}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InvalidScenarioError(f"{p} must hold a mapping at the top level")
    return data


def config_sections(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The raw ``robot`` and ``team`` sections of a ``--config`` file (empty when absent).

    For callers that merge them into a scenario's own sections before
    validating (a config's depots belong to the final team size).
    """
    data = read_mapping_file(path)
    unknown = set(data) - {"robot", "team"}
    if unknown:
        raise InvalidScenarioError(
            f"unknown section(s) in {path}: {', '.join(sorted(unknown))} (allowed: robot, team)")
    sections = []
    for name in ("robot", "team"):
        value = data.get(name) or {}
        if not isinstance(value, Mapping):
            raise InvalidScenarioError(f"config section '{name}' must be a mapping")
        sections.append(dict(value))
    return sections[0], sections[1]


def load_config(path: str | Path) -> tuple[RobotParams, TeamParams]:
    """Read a ``--config`` file: optional sections ``robot`` and ``team``.

    Omitted keys keep the paper's defaults; unknown keys are an error.
    """
    robot, team = config_sections(path)
    return RobotParams.from_dict(robot), TeamParams.from_dict(team)
