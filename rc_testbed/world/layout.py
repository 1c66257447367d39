"""Tracks as data: a closed centre line read from a file, smoothed into a periodic spline.

A layout is a list of centre-line points (metres). The points are joined by a
periodic cubic spline (spline_path.py: heading and curvature continuous all
round, the seam included) resampled every `SAMPLE_SPACING_M` of arc length.
Everything else (centre line at an offset,
projection, lanes, markings, speed profiles) works on those samples, so a
layout obeys the same conventions as the rounded rectangle of track.py: cars
drive counter-clockwise, `s` starts at the first point, `d` is positive to the
left (towards the infield).

Overtaking places are named sections: (name, kind, fraction), a "straight" or a
"corner" at a fraction of the lap from the first point. A file that names none
gets them detected from curvature (`detect_sections`).

File formats (`load_layout`):
  TOML  `points = [[x_m, y_m], ...]` (either direction, the last point joins the
        first), optional `name`, `description`, `lane_width_m`, `line_width_m`,
        `dash_length_m`, `margin_m` and `[[sections]]` tables of name, kind, fraction.
  CSV   one `x_m,y_m` row per point; an optional header row, `#` comments.
Shipped layouts live in assets/tracks/ and load by name (`load_layout("oval")`).
"""

from __future__ import annotations

import csv
import functools
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rc_testbed import paths
from rc_testbed.errors import RCTestbedError
from rc_testbed.world.spline_path import Array, SampledPath, project_on_path, sample_spline

SAMPLE_SPACING_M = 0.05  # resampling step of the spline: 1/6 of a car length, far below a lookahead
# The centre line is a "corner" where its radius is under 10 m: at the 6 m/s cruise
# speed that asks for 3.6 m/s^2 of lateral acceleration, plainly a turn for the expert.
CORNER_CURVATURE_1PM = 0.1
MIN_RUN_M = 1.0  # shorter stretches of one kind (an S-bend's inflection) join their neighbours
SECTION_KINDS = ("straight", "corner")
TRACKS_DIR = paths.ASSETS_DIR / "tracks"
_FILE_KEYS = {"name", "description", "points", "sections", "lane_width_m", "line_width_m", "dash_length_m", "margin_m"}
# A section: (name, kind, fraction of the lap from the first point).
Section = tuple[str, str, float]


class LayoutError(RCTestbedError, ValueError):
    """A layout file or layout that cannot make a track; the message says where and why, in one line."""


@dataclass(frozen=True)
class TrackLayout:
    """A two-lane circuit around a closed centre line (see the module docstring).

    `points` run counter-clockwise (`load_layout` reverses a clockwise file and
    centres the points on the origin, where the floor is). `sections` left empty
    are detected from the centre line's curvature when the layout is made.
    """

    name: str
    points: tuple[tuple[float, float], ...]  # centre-line points (m), counter-clockwise
    lane_width_m: float = 0.9  # one lane, as the rectangle's
    line_width_m: float = 0.05  # painted lines (edges solid, centre dashed)
    dash_length_m: float = 0.6  # centre-line dash and gap length
    margin_m: float = 2.5  # off-track floor beyond the outermost edge
    sections: tuple[Section, ...] = field(default=())

    def __post_init__(self) -> None:
        _check_fields(self)
        check_geometry(self)
        if not self.sections:
            object.__setattr__(self, "sections", detect_sections(self.path, self.corner_flags))
        check_sections(self)

    @functools.cached_property
    def path(self) -> SampledPath:
        """The resampled spline (computed once per layout object)."""
        return sample_spline(self.points, SAMPLE_SPACING_M)

    @functools.cached_property
    def corner_flags(self) -> npt.NDArray[np.bool_]:
        """Per sample, True in a corner (see `classify_samples`)."""
        return classify_samples(self.path)

    def kind_at(self, s: npt.ArrayLike) -> npt.NDArray[np.str_]:
        """'straight' or 'corner' at arc lengths `s` (m), by the nearest sample."""
        path = self.path
        i = np.rint(np.mod(np.asarray(s, dtype=float), path.length_m) / path.spacing_m).astype(int) % path.n
        kinds: npt.NDArray[np.str_] = np.where(self.corner_flags[i], "corner", "straight")
        return kinds

    @property
    def half_width_m(self) -> float:
        """Distance from the centre line to either track edge."""
        return self.lane_width_m

    @property
    def length_m(self) -> float:
        """Centre-line lap length."""
        return self.path.length_m

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields; `TrackLayout.from_dict` rebuilds an equal layout."""
        return {
            "name": self.name,
            "points": [list(p) for p in self.points],
            "lane_width_m": self.lane_width_m,
            "line_width_m": self.line_width_m,
            "dash_length_m": self.dash_length_m,
            "margin_m": self.margin_m,
            "sections": [{"name": n, "kind": k, "fraction": f} for n, k, f in self.sections],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrackLayout:
        fields = dict(data)
        fields["points"] = tuple((float(x), float(y)) for x, y in fields["points"])
        fields["sections"] = _sections_from_tables(fields.get("sections", []), "layout dict")
        return cls(**fields)


# ----- sections -------------------------------------------------------------------------


def classify_samples(path: SampledPath) -> npt.NDArray[np.bool_]:
    """Per sample (N,), True in a corner: |curvature| >= CORNER_CURVATURE_1PM, stretches under MIN_RUN_M merged.

    A short stretch (an S-bend's inflection, a wobble of a drawn line) takes the kind
    of its neighbours, shortest first, so a corner or straight is never a few samples.
    """
    n = path.n
    corner = np.abs(path.curvature_1pm[:-1]) >= CORNER_CURVATURE_1PM
    min_samples = max(int(round(MIN_RUN_M / path.spacing_m)), 1)
    for _ in range(n):
        runs = _runs(corner)
        shortest = min(runs, key=lambda r: r[1] - r[0])
        if len(runs) <= 1 or shortest[1] - shortest[0] >= min_samples:
            break
        idx = np.arange(shortest[0], shortest[1]) % n
        corner[idx] = ~corner[idx]
    corner.setflags(write=False)
    return corner


def kind_runs(flags: npt.NDArray[np.bool_]) -> list[tuple[str, int, int]]:
    """Maximal stretches of one kind in driving order: (kind, first sample, sample after the last).

    The end index may pass N (a stretch across the seam); a lap of one kind is one run from 0.
    """
    return [("corner" if flags[a % len(flags)] else "straight", a, b) for a, b in _runs(flags)]


def _runs(flags: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Circular runs of equal flags as (start, end) with start in [0, n), end > start (may pass n)."""
    n = len(flags)
    changes = np.flatnonzero(flags != np.roll(flags, 1))  # a run starts at each change
    if len(changes) == 0:
        return [(0, n)]
    ends = np.append(changes[1:], changes[0] + n)
    return [(int(a), int(b)) for a, b in zip(changes, ends)]


def detect_sections(path: SampledPath, flags: npt.NDArray[np.bool_]) -> tuple[Section, ...]:
    """A section per stretch of one kind, numbered in driving order: mid-straight, or the corner's apex
    (where it has turned half its angle)."""
    sections: list[Section] = []
    counts = {"straight": 0, "corner": 0}
    for kind, a, b in kind_runs(flags):
        idx = np.arange(a, b)
        where = (a + b) // 2
        if kind == "corner":
            turned = np.cumsum(np.abs(path.curvature_1pm[idx % path.n]))
            where = int(idx[np.searchsorted(turned, 0.5 * turned[-1])])
        counts[kind] += 1
        fraction = round(float(path.s_m[where % path.n]) / path.length_m, 6)
        sections.append((f"{kind}_{counts[kind]}", kind, fraction))
    return tuple(sections)


# ----- validation -----------------------------------------------------------------------


def _check_fields(layout: TrackLayout) -> None:
    where = f"track layout {layout.name!r}"
    if len(layout.points) < 4:
        raise LayoutError(f"{where}: needs at least 4 centre-line points, got {len(layout.points)}")
    p = np.asarray(layout.points, dtype=float)
    if p.shape != (len(layout.points), 2) or not np.all(np.isfinite(p)):
        raise LayoutError(f"{where}: points must be finite (x_m, y_m) pairs")
    gaps = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if gaps.min() < 1e-3:
        i = int(np.argmin(gaps))
        raise LayoutError(f"{where}: points {i} and {(i + 1) % len(p)} coincide (closer than 1 mm)")
    if _signed_area(p) <= 0:
        raise LayoutError(f"{where}: points run clockwise; list them counter-clockwise (load_layout reverses a file)")
    if not layout.lane_width_m > 0 or not 0 < layout.line_width_m < layout.lane_width_m:
        raise LayoutError(f"{where}: need lane_width_m > line_width_m > 0")
    if not layout.dash_length_m > 0 or not layout.margin_m >= 0:
        raise LayoutError(f"{where}: need dash_length_m > 0 and margin_m >= 0")


def check_geometry(layout: TrackLayout) -> None:
    """Raise LayoutError unless the spline makes a track: radius above the lane width, no crossing, no overlap."""
    where, path = f"track layout {layout.name!r}", layout.path
    k = np.abs(path.curvature_1pm[:-1])
    i = int(np.argmax(k))
    if k[i] * layout.lane_width_m >= 1.0:
        raise LayoutError(
            f"{where}: the centre line turns with radius {1 / k[i]:.2f} m at ({path.x_m[i]:.2f}, {path.y_m[i]:.2f}) m, "
            f"tighter than lane_width_m ({layout.lane_width_m}) allows: the inner edge would fold over"
        )
    crossing = _self_crossing(path.x_m[::4], path.y_m[::4])
    if crossing is not None:
        raise LayoutError(f"{where}: the centre line crosses itself near ({crossing[0]:.2f}, {crossing[1]:.2f}) m")
    # Each edge point must project back onto its own sample: otherwise two parts of
    # the track overlap there (legs of a hairpin too close together).
    s = path.s_m[:-1]
    for side in (1.0, -1.0):
        d0 = side * layout.half_width_m
        ex = path.x_m[:-1] - np.sin(path.heading_rad[:-1]) * d0
        ey = path.y_m[:-1] + np.cos(path.heading_rad[:-1]) * d0
        s1, d1 = project_on_path(path, ex, ey)
        off = np.abs(np.mod(s1 - s + 0.5 * path.length_m, path.length_m) - 0.5 * path.length_m)
        bad = np.flatnonzero((off > 2 * path.spacing_m) | (np.abs(d1 - d0) > 1e-6))
        if len(bad):
            j = int(bad[0])
            raise LayoutError(
                f"{where}: the track's edges overlap near ({ex[j]:.2f}, {ey[j]:.2f}) m: two parts of the centre "
                f"line pass closer than twice lane_width_m ({2 * layout.lane_width_m} m)"
            )


def check_sections(layout: TrackLayout) -> None:
    """Raise LayoutError for a bad section: unknown kind, fraction outside [0, 1), a kind the geometry denies."""
    where, path = f"track layout {layout.name!r}", layout.path
    names = [name for name, _, _ in layout.sections]
    if len(set(names)) != len(names):
        raise LayoutError(f"{where}: section names must be unique, got {names}")
    for name, kind, fraction in layout.sections:
        if not name or name in SECTION_KINDS:
            raise LayoutError(f"{where}: a section needs a name other than {list(SECTION_KINDS)}, got {name!r}")
        if kind not in SECTION_KINDS:
            raise LayoutError(f"{where}: section {name!r} has kind {kind!r}; kinds are {list(SECTION_KINDS)}")
        if not 0.0 <= fraction < 1.0:
            raise LayoutError(f"{where}: section {name!r} needs a fraction in [0, 1), got {fraction}")
        actual = str(layout.kind_at(fraction * path.length_m))
        if actual != kind:
            k = float(np.interp(fraction * path.length_m, path.s_m, path.curvature_1pm))
            radius = f"radius {1 / abs(k):.1f} m" if k else "no curvature"
            raise LayoutError(
                f"{where}: section {name!r} is marked {kind} but the centre line is a {actual} there ({radius}; "
                f"corners are tighter than {1 / CORNER_CURVATURE_1PM:.0f} m)"
            )


def _signed_area(p: Array) -> float:
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def _self_crossing(x: Array, y: Array) -> tuple[float, float] | None:
    """A point where the closed polyline through (x, y) crosses itself, or None."""
    ax, ay, bx, by = x[:-1], y[:-1], x[1:], y[1:]
    n = len(ax)

    def orient(px: Array, py: Array, qx: Array, qy: Array, rx: Array, ry: Array) -> Array:
        result: Array = np.sign((qx - px) * (ry - py) - (qy - py) * (rx - px))
        return result

    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the closing segment touches the first
    i, j = i[keep], j[keep]
    o1 = orient(ax[i], ay[i], bx[i], by[i], ax[j], ay[j])
    o2 = orient(ax[i], ay[i], bx[i], by[i], bx[j], by[j])
    o3 = orient(ax[j], ay[j], bx[j], by[j], ax[i], ay[i])
    o4 = orient(ax[j], ay[j], bx[j], by[j], bx[i], by[i])
    hit = np.flatnonzero((o1 * o2 < 0) & (o3 * o4 < 0))
    if len(hit) == 0:
        return None
    k = int(i[hit[0]])
    return float(ax[k]), float(ay[k])


# ----- files ----------------------------------------------------------------------------


def shipped_layouts() -> list[str]:
    """Names of the layouts in assets/tracks/."""
    return sorted(p.stem for p in TRACKS_DIR.glob("*.toml"))


def load_layout(path_or_name: str | Path, **overrides: Any) -> TrackLayout:
    """A layout from a shipped name ("oval") or a .toml / .csv file; `overrides` replace file fields.

    The points are centred on the origin (their bounding box's middle) and turned
    counter-clockwise if the file lists them clockwise (section fractions follow).
    Raises LayoutError with one line naming the file and the problem.
    """
    path = _resolve(path_or_name)
    where = str(path)
    try:
        fields: dict[str, Any]
        if path.suffix.lower() == ".csv":
            fields = {"name": path.stem, "points": _read_csv(path), "sections": ()}
        else:
            fields = _read_toml(path)
        unknown = sorted(set(overrides) - (_FILE_KEYS - {"description"}))
        if unknown:
            raise LayoutError(f"unknown layout field(s) {unknown}; valid: {sorted(_FILE_KEYS - {'description'})}")
        fields.update(overrides)
        fields["points"], fields["sections"] = _normalised(fields["points"], fields["sections"])
        return TrackLayout(**fields)
    except LayoutError as err:
        raise LayoutError(f"{where}: {err}") from None
    except (OSError, ValueError, TypeError, KeyError, tomllib.TOMLDecodeError) as err:
        raise LayoutError(f"{where}: {err}") from None


def scaled_layout(layout: TrackLayout, scale: float, **fields: Any) -> TrackLayout:
    """The layout's centre line scaled by `scale` about the origin (sections keep their fractions)."""
    points = tuple((x * scale, y * scale) for x, y in layout.points)
    return replace(layout, points=points, **fields)


def _resolve(path_or_name: str | Path) -> Path:
    text = str(path_or_name)
    if isinstance(path_or_name, Path) or Path(text).suffix.lower() in (".toml", ".csv") or "/" in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise LayoutError(f"track layout file {text!r} not found")
        return path
    shipped = shipped_layouts()
    if text not in shipped:
        raise LayoutError(
            f"unknown track layout {text!r}; shipped layouts are {shipped}, or give a path to a .toml or .csv file"
        )
    return paths.asset(f"tracks/{text}.toml")


def _read_toml(path: Path) -> dict[str, Any]:
    with open(path, "rb") as handle:
        table = tomllib.load(handle)
    unknown = sorted(set(table) - _FILE_KEYS)
    if unknown:
        raise LayoutError(f"unknown key(s) {unknown}; valid: {sorted(_FILE_KEYS)}")
    if "points" not in table:
        raise LayoutError("no `points` list of [x_m, y_m] pairs")
    fields = {k: v for k, v in table.items() if k != "description"}
    fields.setdefault("name", path.stem)
    fields["points"] = _point_pairs(table["points"])
    fields["sections"] = _sections_from_tables(table.get("sections", []), "sections")
    return fields


def _read_csv(path: Path) -> list[tuple[float, float]]:
    rows: list[tuple[float, float]] = []
    header_allowed = True  # the first data line may name the columns
    with open(path, newline="") as handle:
        for number, row in enumerate(csv.reader(handle), start=1):
            cells = [c.strip() for c in row]
            if not any(cells) or cells[0].startswith("#"):
                continue
            try:
                rows.append((float(cells[0]), float(cells[1])))
            except (ValueError, IndexError):
                if not header_allowed:
                    raise LayoutError(f"line {number}: expected `x_m,y_m`, got {','.join(cells)!r}") from None
            header_allowed = False
    return rows


def _point_pairs(value: Any) -> list[tuple[float, float]]:
    try:
        pairs = [(float(x), float(y)) for x, y in value]
    except (TypeError, ValueError):
        raise LayoutError("`points` must be a list of [x_m, y_m] pairs") from None
    return pairs


def _sections_from_tables(tables: Any, where: str) -> tuple[Section, ...]:
    sections = []
    for table in tables:
        if not isinstance(table, dict) or set(table) != {"name", "kind", "fraction"}:
            raise LayoutError(f"each of {where} needs exactly name, kind and fraction, got {table!r}")
        sections.append((str(table["name"]), str(table["kind"]), float(table["fraction"])))
    return tuple(sections)


def _normalised(
    points: list[tuple[float, float]] | tuple[tuple[float, float], ...], sections: tuple[Section, ...]
) -> tuple[tuple[tuple[float, float], ...], tuple[Section, ...]]:
    """Points centred on their bounding box, counter-clockwise from the same first point."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) >= 3 and _signed_area(p) < 0:
        p = np.concatenate([p[:1], p[1:][::-1]])
        sections = tuple((n, k, round((1.0 - f) % 1.0, 6)) for n, k, f in sections)
    if len(p):
        p = p - 0.5 * (p.min(axis=0) + p.max(axis=0))
    return tuple((float(x), float(y)) for x, y in p), sections
