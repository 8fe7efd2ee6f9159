"""Loader for the KTH floor-plan XML format (Aydemir et al.; LibFloorplan's reader is the reference).

The format, as far as this loader reads it::

    <floor BuildingName="..." FloorName="...">
      <Scale PixelDistance="100" RealDistance="2.5"/>     <!-- metres per pixel = Real / Pixel -->
      <space name="R1" type="OFF">                         <!-- type CORR = corridor -->
        <contour>
          <centroid x="..." y="..."/>  <extent minx=".." miny=".." maxx=".." maxy=".."/>
          <linesegment x1="" y1="" x2="" y2="" type="Wall|Window|Portal" target="R2"/>
          ...                                              <!-- (MIT variant: <point x y/>) -->
        </contour>
        <portal type="..." target="R2"> ... </portal>       <!-- graph edges; not needed here -->
      </space>
    </floor>

Rasterization: each space's contour polygon is free (and labelled), its Wall/Window segments are
drawn as obstacles ``wall_thickness_m`` thick, Portal segments are cleared again (doors), and all
cells outside every space are void. Any fault raises ``KTHFormatError`` naming the file and the
element at fault.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np

from ctramp_floorplan.grid import FREE, OBSTACLE, VOID, FloorPlan

MAX_CELLS = 8000  # per side; a wrong Scale would otherwise allocate gigabytes


class KTHFormatError(ValueError):
    """A KTH floor-plan XML file is malformed; the message names the file and the element."""


def _describe(el: ET.Element) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in el.attrib.items())
    return f"<{el.tag}{' ' + attrs if attrs else ''}>"


def _number(path: Path, el: ET.Element, attr: str, where: str) -> float:
    raw = el.get(attr)
    if raw is None:
        raise KTHFormatError(f"{path}: {_describe(el)} {where}: attribute '{attr}' is missing")
    try:
        value = float(raw)
    except ValueError:
        raise KTHFormatError(f"{path}: {_describe(el)} {where}: attribute '{attr}'={raw!r} is not a number") from None
    if not np.isfinite(value):
        raise KTHFormatError(f"{path}: {_describe(el)} {where}: attribute '{attr}'={raw!r} is not finite")
    return value


def _read_space(path: Path, space: ET.Element, index: int) -> tuple[str, list, list]:
    """(kind, polygon [(x, y) px], segments [(x1, y1, x2, y2, type)]) of one <space>."""
    where = f"(space #{index + 1}, name {space.get('name')!r})"
    contour = space.find("contour")
    if contour is None:
        raise KTHFormatError(f"{path}: {_describe(space)} {where}: no <contour> element")
    segments, polygon = [], []
    for k, el in enumerate(contour):
        if el.tag == "linesegment":
            w = f"{where}, linesegment #{k + 1}"
            seg = tuple(_number(path, el, a, w) for a in ("x1", "y1", "x2", "y2"))
            segments.append((*seg, el.get("type", "Wall")))
            polygon.append(seg[:2])
        elif el.tag == "point":
            polygon.append((_number(path, el, "x", where), _number(path, el, "y", where)))
    if len(polygon) < 3:
        raise KTHFormatError(f"{path}: {_describe(space)} {where}: contour has {len(polygon)} "
                             f"vertices, a polygon needs at least 3")
    if not segments:  # MIT variant: the point polygon is the wall outline
        segments = [(*polygon[i], *polygon[(i + 1) % len(polygon)], "Wall") for i in range(len(polygon))]
    kind = "corridor" if "CORR" in (space.get("type") or "").upper() else "room"
    return kind, polygon, segments


def load_kth_xml(path: str | Path, resolution_m: float = 0.1, wall_thickness_m: float = 0.1,
                 margin_m: float = 0.6, metres_per_pixel: float | None = None) -> FloorPlan:
    """Read and rasterize one KTH floor-plan XML file at ``resolution_m`` per cell.

    ``metres_per_pixel`` overrides the file's <Scale> (needed when a file has none).
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise KTHFormatError(f"{path}: not well-formed XML at line {line}, column {col} ({exc})") from None
    except OSError as exc:
        raise KTHFormatError(f"{path}: cannot read ({exc})") from None
    if root.tag != "floor":
        raise KTHFormatError(f"{path}: root element {_describe(root)}: expected <floor>")
    if metres_per_pixel is None:
        scale = root.find("Scale")
        if scale is None:
            raise KTHFormatError(f"{path}: {_describe(root)} has no <Scale PixelDistance RealDistance> "
                                 f"element (pass metres_per_pixel)")
        px = _number(path, scale, "PixelDistance", "(scale)")
        real = _number(path, scale, "RealDistance", "(scale)")
        if px <= 0 or real <= 0:
            raise KTHFormatError(f"{path}: {_describe(scale)}: distances must be positive")
        metres_per_pixel = real / px
    spaces = [_read_space(path, s, i) for i, s in enumerate(root.iter("space"))]
    if not spaces:
        raise KTHFormatError(f"{path}: {_describe(root)} contains no <space> element")

    pts = np.array([p for _, poly, _ in spaces for p in poly], np.float64) * metres_per_pixel
    lo = pts.min(axis=0) - margin_m
    size = np.ceil((pts.max(axis=0) + margin_m - lo) / resolution_m).astype(int) + 1  # (x, y)
    if size.max() > MAX_CELLS:
        raise KTHFormatError(f"{path}: plan is {size[0]} x {size[1]} cells at {resolution_m} m; check its "
                             f"<Scale> (metres per pixel {metres_per_pixel:g})")
    shift = 4  # cv2 fixed-point: sub-cell precision for polygon and line coordinates

    def to_cells(xy: np.ndarray) -> np.ndarray:
        return np.round(((xy * metres_per_pixel - lo) / resolution_m) * (1 << shift)).astype(np.int32)

    grid = np.full((size[1], size[0]), VOID, np.uint8)
    labels = np.zeros(grid.shape, np.int32)
    kinds = []
    for k, (kind, poly, _) in enumerate(spaces, start=1):
        contour = to_cells(np.asarray(poly)).reshape(-1, 1, 2)
        cv2.fillPoly(grid, [contour], FREE, cv2.LINE_8, shift)
        cv2.fillPoly(labels, [contour], k, cv2.LINE_8, shift)
        kinds.append(kind)
    thick = max(1, int(round(wall_thickness_m / resolution_m)))
    portals = []
    for _, _, segments in spaces:
        for x1, y1, x2, y2, typ in segments:
            a, b = to_cells(np.array([x1, y1])), to_cells(np.array([x2, y2]))
            if typ.lower() == "portal":
                portals.append((a, b))
            else:
                cv2.line(grid, tuple(int(v) for v in a), tuple(int(v) for v in b), OBSTACLE, thick, cv2.LINE_8, shift)
    for a, b in portals:  # doors: cleared after every wall is drawn
        door = np.zeros(grid.shape, np.uint8)
        cv2.line(door, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, thick, cv2.LINE_8, shift)
        grid[(door > 0) & (grid == OBSTACLE) & (labels > 0)] = FREE
    name = f"{root.get('BuildingName', path.stem)}_{root.get('FloorName', '')}".rstrip("_")
    return FloorPlan(grid, resolution_m, labels, kinds, name=name)


def load_kth_dir(directory: str | Path, **kwargs) -> list[tuple[Path, FloorPlan | KTHFormatError]]:
    """Every ``*.xml`` under ``directory`` (sorted), each with its plan or the error it raised."""
    out: list[tuple[Path, FloorPlan | KTHFormatError]] = []
    for p in sorted(Path(directory).rglob("*.xml")):
        try:
            out.append((p, load_kth_xml(p, **kwargs)))
        except KTHFormatError as exc:
            out.append((p, exc))
    return out
