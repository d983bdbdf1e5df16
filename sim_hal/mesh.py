"""The playground as flat polygons for the renderer: floor layers, room walls, prisms, decals.

Everything the camera can see is one of:

* a *floor layer* (the lab floor, the playground's mat, the goal region, the dock plate), all in
  the plane z = 0 and drawn first, bottom layer first;
* a *room wall*, an inward-facing rectangle of the lab room (the camera is always inside the
  room, so these never hide anything else and are drawn right after the floor);
* a *prism*, a convex solid standing on the floor (the three playground walls, the box): its
  faces pointing away from the camera are culled, the rest cannot overlap one another, and
  prisms are drawn in an order :mod:`sim_hal.render` finds from lines separating them;
* a *decal* (the goal's and the dock's panels), drawn right after the face it hangs on.

Colours are BGR bases under neutral light, chosen so the default HSV ranges of the vision
config find the box (red-orange), the goal (blue) and the charger (green), and so every other
surface is too grey to be mistaken for them.
"""

from __future__ import annotations

from dataclasses import field

from robotd.records import record
from sim_hal.layout import (
    DOCK,
    DOCK_PANEL,
    GOAL,
    GOAL_PANEL,
    PLAYGROUND,
    ROOM,
    ROOM_WALL_HEIGHT_M,
    WALLS,
    Panel,
    Rect,
)

Colour = tuple[float, float, float]  # B, G, R
Vec3 = tuple[float, float, float]

CEILING_BGR: Colour = (188.0, 192.0, 196.0)
LAB_FLOOR_BGR: Colour = (92.0, 102.0, 112.0)
MAT_BGR: Colour = (160.0, 170.0, 176.0)
GOAL_FLOOR_BGR: Colour = (170.0, 80.0, 22.0)
DOCK_FLOOR_BGR: Colour = (72.0, 76.0, 80.0)
ROOM_WALL_BGR: Colour = (148.0, 158.0, 166.0)
WALL_BGR: Colour = (212.0, 216.0, 219.0)
GOAL_PANEL_BGR: Colour = (190.0, 90.0, 25.0)
DOCK_PANEL_BGR: Colour = (50.0, 170.0, 40.0)
BOX_BGR: Colour = (40.0, 62.0, 212.0)


@record(slots=True)
class Face:
    """A planar convex polygon: vertex indices (counter-clockwise seen from outside), normal."""

    vertices: list[int]
    normal: Vec3
    colour: Colour
    offset: float = 0.0  # normal . (any point of the face): the camera sees it from above this
    decals: list[Face] = field(default_factory=list)


@record
class Prism:
    """A convex solid on the floor: its faces and its footprint (counter-clockwise)."""

    name: str
    faces: list[Face]
    footprint: list[tuple[float, float]]


@record
class Mesh:
    """The static scene: one vertex list and the polygons over it."""

    vertices: list[Vec3] = field(default_factory=list)
    floor: list[Face] = field(default_factory=list)
    room: list[Face] = field(default_factory=list)
    prisms: list[Prism] = field(default_factory=list)

    def add(self, points: list[Vec3]) -> list[int]:
        """Append vertices; their indices."""
        start = len(self.vertices)
        self.vertices.extend(points)
        return list(range(start, start + len(points)))


def _floor_rect(mesh: Mesh, rect: Rect, colour: Colour) -> Face:
    points = [(x, y, 0.0) for x, y in rect.corners()]
    return Face(mesh.add(points), (0.0, 0.0, 1.0), colour)


def prism_faces(first: int, footprint: list[tuple[float, float]], colour: Colour,
                ) -> list[Face]:
    """The faces of a prism whose bottom ring starts at vertex ``first``, top ring after it.

    The footprint must be counter-clockwise; side ``i`` joins corners ``i`` and ``i + 1``.
    """
    n = len(footprint)
    faces = []
    for i in range(n):
        j = (i + 1) % n
        (x0, y0), (x1, y1) = footprint[i], footprint[j]
        length = ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
        normal = ((y1 - y0) / length, -(x1 - x0) / length, 0.0)
        faces.append(Face([first + i, first + j, first + n + j, first + n + i], normal, colour,
                          normal[0] * x0 + normal[1] * y0))
    faces.append(Face([first + n + i for i in range(n)], (0.0, 0.0, 1.0), colour))
    return faces


def prism_vertices(footprint: list[tuple[float, float]], height_m: float) -> list[Vec3]:
    """The bottom ring then the top ring of a prism's vertices."""
    return ([(x, y, 0.0) for x, y in footprint] + [(x, y, height_m) for x, y in footprint])


def _panel_face(mesh: Mesh, panel: Panel, colour: Colour) -> Face:
    nx, ny = panel.normal
    a, b, z0, z1 = panel.span_min_m, panel.span_max_m, panel.z_min_m, panel.z_max_m
    w = panel.face_offset_m
    if nx != 0.0:  # on a face of constant x
        points = [(w, a, z0), (w, b, z0), (w, b, z1), (w, a, z1)]
    else:
        points = [(a, w, z0), (b, w, z0), (b, w, z1), (a, w, z1)]
    return Face(mesh.add(points), (nx, ny, 0.0), colour)


def build_mesh() -> Mesh:
    """The static PBIG scene."""
    mesh = Mesh()
    mesh.floor = [
        _floor_rect(mesh, ROOM, LAB_FLOOR_BGR),
        _floor_rect(mesh, PLAYGROUND, MAT_BGR),
        _floor_rect(mesh, GOAL, GOAL_FLOOR_BGR),
        _floor_rect(mesh, DOCK, DOCK_FLOOR_BGR),
    ]
    h = ROOM_WALL_HEIGHT_M
    x0, y0, x1, y1 = ROOM.x_min, ROOM.y_min, ROOM.x_max, ROOM.y_max
    for points, normal in (
        ([(x0, y1, 0.0), (x0, y0, 0.0), (x0, y0, h), (x0, y1, h)], (1.0, 0.0, 0.0)),
        ([(x1, y0, 0.0), (x1, y1, 0.0), (x1, y1, h), (x1, y0, h)], (-1.0, 0.0, 0.0)),
        ([(x0, y0, 0.0), (x1, y0, 0.0), (x1, y0, h), (x0, y0, h)], (0.0, 1.0, 0.0)),
        ([(x1, y1, 0.0), (x0, y1, 0.0), (x0, y1, h), (x1, y1, h)], (0.0, -1.0, 0.0)),
    ):
        mesh.room.append(Face(mesh.add(points), normal, ROOM_WALL_BGR))
    panels = {GOAL_PANEL.wall: (GOAL_PANEL, GOAL_PANEL_BGR),
              DOCK_PANEL.wall: (DOCK_PANEL, DOCK_PANEL_BGR)}
    for wall in WALLS:
        footprint = list(wall.footprint.corners())
        first = mesh.add(prism_vertices(footprint, wall.height_m))[0]
        faces = prism_faces(first, footprint, WALL_BGR)
        if wall.name in panels:
            panel, colour = panels[wall.name]
            host = next(f for f in faces if f.normal[:2] == panel.normal)
            host.decals.append(_panel_face(mesh, panel, colour))
        mesh.prisms.append(Prism(wall.name, faces, footprint))
    for face in [*mesh.floor, *mesh.room, *(f for p in mesh.prisms for f in p.faces)]:
        x, y, z = mesh.vertices[face.vertices[0]]
        face.offset = face.normal[0] * x + face.normal[1] * y + face.normal[2] * z
    return mesh
