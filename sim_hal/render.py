"""The simulated camera: BGR frames of the playground through a pinhole on the pan/tilt head.

The geometry is :class:`robotd.hal.camera_model.PinholeCamera`, the very model the vision code
uses to turn pixels back into bearings, so a box at a known pose lands on the pixel the vision
code expects (to well within a pixel with the noise off; a test checks it).

How a frame is made, all per polygon, nothing per pixel in Python:

1. every vertex of the scene (:mod:`sim_hal.mesh`, plus the box's eight) goes into the camera
   frame in one matrix product;
2. polygons facing away are culled; the rest are clipped against the near plane and a guard
   band around the image (so no projected coordinate can overflow), projected, and filled with
   ``cv2.fillConvexPoly`` at 1/16 pixel precision in painter's order: ceiling colour, floor
   layers, room walls, then the prisms (walls, box) ordered by lines that separate their
   footprints (for two disjoint convex solids such a line exists among their edges, and the
   one on the camera's side of it is drawn last), each with its decals after its face;
3. each face's colour is its base colour times Lambertian shading under the episode's light,
   times the light's slowly drifting brightness and colour cast (:mod:`sim_hal.lighting`);
4. sensor noise is added from a bank of Gaussian noise drawn once per episode from the
   episode's sensor seed, read at an offset that a hash of the frame's time picks: cheap, and
   the same frame time always gets the same noise whatever was rendered before.

The frame buffers and the noise bank are allocated once.  :meth:`Renderer.render` alternates
between two buffers, so the previous frame stays intact while the next one is drawn.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from robotd.hal.camera_model import PinholeCamera
from robotd.records import record
from sim_hal.collide import square_corners
from sim_hal.lighting import Lighting
from sim_hal.mesh import BOX_BGR, CEILING_BGR, Face, Mesh, Prism, build_mesh, prism_faces
from sim_hal.world import SceneState

_SHIFT = 4  # fillConvexPoly's fractional bits: vertices at 1/16 pixel
_SCALE = float(1 << _SHIFT)
_NEAR_M = 0.01
_MASK64 = (1 << 64) - 1

if TYPE_CHECKING:  # annotations only: numpy.typing costs ~4 ms at start
    import numpy.typing as npt

    Image = npt.NDArray[np.uint8]


@record(frozen=True)
class RenderParams:
    """The sensor: noise level (digital numbers, std) and the noise bank's slack."""

    noise_sigma: float = 3.0
    bank_slack: float = 0.5  # extra bank length over one frame, as a fraction of a frame

    def __post_init__(self) -> None:
        if not 0 <= self.noise_sigma <= 50:
            raise ValueError(f"noise_sigma must be in [0, 50], got {self.noise_sigma}")
        if not 0.05 <= self.bank_slack <= 4:
            raise ValueError(f"bank_slack must be in [0.05, 4], got {self.bank_slack}")


Vec3Rows = tuple[float, float, float]


def camera_rotation(yaw_rad: float, pitch_rad: float) -> tuple[Vec3Rows, Vec3Rows, Vec3Rows]:
    """Rows of the world-to-camera rotation: the camera's x (right), y (down), z (forward)."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    forward = (cp * cy, cp * sy, sp)
    right = (sy, -cy, 0.0)
    down = (forward[1] * right[2] - forward[2] * right[1],
            forward[2] * right[0] - forward[0] * right[2],
            forward[0] * right[1] - forward[1] * right[0])
    return right, down, forward


class Renderer:
    """Renders :class:`~sim_hal.world.SceneState` views into BGR ``uint8`` frames."""

    def __init__(self, camera: PinholeCamera | None = None,
                 params: RenderParams | None = None) -> None:
        self.camera = camera or PinholeCamera()
        self.params = params or RenderParams()
        w, h = self.camera.width_px, self.camera.height_px
        self._buffers = (np.empty((h, w, 3), np.uint8), np.empty((h, w, 3), np.uint8))
        self._next = 0
        self._mesh: Mesh = build_mesh()
        self._static_count = len(self._mesh.vertices)
        self._vertices = np.zeros((self._static_count + 8, 3))
        self._vertices[: self._static_count] = np.asarray(self._mesh.vertices, dtype=float)
        box_footprint = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]  # replaced per frame
        self._box = Prism("box", prism_faces(self._static_count, box_footprint, BOX_BGR),
                          box_footprint)
        statics = [p.footprint for p in self._mesh.prisms]
        self._static_separators = [[_separator(a, b) for b in statics] for a in statics]
        self._frame_bytes = w * h * 3
        self._bank_seed: int | None = None
        self._bank_pos = np.zeros(0, np.uint8)
        self._bank_neg = np.zeros(0, np.uint8)
        self._shade_cache: tuple[Lighting | None, dict[int, float]] = (None, {})
        f = self.camera.focal_px
        # Guard band: projected coordinates stay within two image sizes of the image.
        self._guard_x = (2.0 * w) / f
        self._guard_y = (2.0 * h) / f

    # --- geometry -------------------------------------------------------------------------

    def to_camera(self, scene: SceneState, x_m: float, y_m: float,
                  z_m: float) -> tuple[float, float, float]:
        """A world point in the camera frame of ``scene`` (x right, y down, z forward)."""
        rows = camera_rotation(scene.camera_yaw_rad, scene.camera_pitch_rad)
        d = (x_m - scene.camera_x_m, y_m - scene.camera_y_m, z_m - scene.camera_z_m)
        x, y, z = (r[0] * d[0] + r[1] * d[1] + r[2] * d[2] for r in rows)
        return x, y, z

    def project(self, scene: SceneState, x_m: float, y_m: float,
                z_m: float) -> tuple[float, float] | None:
        """Pixel (u, v) of a world point, or ``None`` behind the camera."""
        return self.camera.project(*self.to_camera(scene, x_m, y_m, z_m))

    def box_corners(self, scene: SceneState) -> list[tuple[float, float, float]]:
        """The box's eight corners in world coordinates (bottom ring, then top ring)."""
        half = scene.box_size_m / 2.0
        footprint = square_corners(scene.box_x_m, scene.box_y_m,
                                   math.cos(scene.box_heading_rad),
                                   math.sin(scene.box_heading_rad), half)
        return ([(x, y, 0.0) for x, y in footprint]
                + [(x, y, scene.box_size_m) for x, y in footprint])

    # --- rendering ------------------------------------------------------------------------

    def render(self, scene: SceneState, out: Image | None = None) -> Image:
        """Draw the scene; returns ``out`` or the next of the renderer's two buffers."""
        if out is None:
            out = self._buffers[self._next]
            self._next ^= 1
        elif out.shape != self._buffers[0].shape or out.dtype != np.uint8:
            raise ValueError(f"out must be uint8 of shape {self._buffers[0].shape}")
        gains = scene.lighting.gains_bgr(scene.time_s)
        shades = self._shades(scene.lighting)
        out[:] = _lit(CEILING_BGR, 1.0, gains)

        corners = self.box_corners(scene)
        self._vertices[self._static_count:] = corners
        self._box.footprint = [(x, y) for x, y, _ in corners[:4]]
        for face, (i, j) in zip(self._box.faces, ((0, 1), (1, 2), (2, 3), (3, 0)), strict=False):
            (x0, y0), (x1, y1) = self._box.footprint[i], self._box.footprint[j]
            length = math.hypot(x1 - x0, y1 - y0)
            face.normal = ((y1 - y0) / length, -(x1 - x0) / length, 0.0)
            face.offset = face.normal[0] * x0 + face.normal[1] * y0
        self._box.faces[4].offset = scene.box_size_m  # the top

        rows = camera_rotation(scene.camera_yaw_rad, scene.camera_pitch_rad)
        eye = (scene.camera_x_m, scene.camera_y_m, scene.camera_z_m)
        cam = (self._vertices - np.asarray(eye)) @ np.asarray(rows).T
        points: list[list[float]] = cam.tolist()

        mesh = self._mesh
        for face in mesh.floor:
            self._fill(out, face, points, _lit(face.colour, 1.0, gains))
        for face in mesh.room:
            self._fill(out, face, points, _lit(face.colour, shades[id(face)], gains))
        for prism in self._draw_order(eye):
            for face in prism.faces:
                n = face.normal
                if eye[0] * n[0] + eye[1] * n[1] + eye[2] * n[2] <= face.offset:
                    continue  # faces away from the camera
                shade = shades.get(id(face))
                if shade is None:
                    shade = scene.lighting.shade(*n)
                self._fill(out, face, points, _lit(face.colour, shade, gains))
                for decal in face.decals:
                    self._fill(out, decal, points, _lit(decal.colour, shade, gains))
        self._add_noise(out, scene)
        return out

    def _fill(self, out: Image, face: Face, points: list[list[float]],
              colour: tuple[float, float, float]) -> None:
        poly = [points[i] for i in face.vertices]
        gx, gy = self._guard_x, self._guard_y
        if not all(p[2] > _NEAR_M and abs(p[0]) < gx * p[2] and abs(p[1]) < gy * p[2]
                   for p in poly):
            poly = _clip(poly, gx, gy)
            if len(poly) < 3:
                return
        cam = self.camera
        f, cx, cy = cam.focal_px * _SCALE, cam.cx * _SCALE, cam.cy * _SCALE
        pixels = np.array([(cx + f * p[0] / p[2], cy + f * p[1] / p[2]) for p in poly])
        cv2.fillConvexPoly(out, np.rint(pixels).astype(np.int32), colour, cv2.LINE_8, _SHIFT)

    def _shades(self, lighting: Lighting) -> dict[int, float]:
        """Shading of every static face under this episode's light, cached per episode."""
        cached_for, shades = self._shade_cache
        if cached_for is not lighting:
            shades = {}
            for face in self._mesh.room:
                shades[id(face)] = lighting.shade(*face.normal)
            for prism in self._mesh.prisms:
                for face in prism.faces:
                    shades[id(face)] = lighting.shade(*face.normal)
            self._shade_cache = (lighting, shades)
        return shades

    def _draw_order(self, eye: tuple[float, float, float]) -> list[Prism]:
        """Far to near: each prism after every prism it may hide."""
        prisms = [*self._mesh.prisms, self._box]
        n = len(prisms)
        before: list[list[int]] = [[] for _ in range(n)]  # before[j]: drawn before j
        box = n - 1
        for i in range(n):
            for j in range(i + 1, n):
                if j == box:
                    separator = _separator(prisms[i].footprint, prisms[j].footprint)
                else:
                    separator = self._static_separators[i][j]
                if separator is None:
                    continue
                nx, ny, middle = separator  # i lies below the line, j above it
                if eye[0] * nx + eye[1] * ny >= middle:
                    before[j].append(i)  # the camera is on j's side: j may hide i
                else:
                    before[i].append(j)
        drawn: list[Prism] = []
        done = [False] * n
        while len(drawn) < n:
            ready = [k for k in range(n) if not done[k] and all(done[m] for m in before[k])]
            if not ready:  # no consistent order (cannot happen here): farthest first
                ready = [max((k for k in range(n) if not done[k]),
                             key=lambda k: _distance2(prisms[k].footprint, eye))]
            for k in ready:
                drawn.append(prisms[k])
                done[k] = True
        return drawn

    # --- sensor noise ---------------------------------------------------------------------

    def _add_noise(self, out: Image, scene: SceneState) -> None:
        sigma = self.params.noise_sigma
        if sigma <= 0.0:
            return
        if self._bank_seed != scene.sensor_seed:
            self._fill_bank(scene.sensor_seed, sigma)
        n = self._frame_bytes
        span = self._bank_pos.size - n
        stamp = round(scene.time_s * 1000.0)
        offset = _splitmix64((scene.sensor_seed + stamp * 0x9E3779B97F4A7C15) & _MASK64) % span
        shape = out.shape
        cv2.add(out, self._bank_pos[offset:offset + n].reshape(shape), dst=out)
        cv2.subtract(out, self._bank_neg[offset:offset + n].reshape(shape), dst=out)

    def _fill_bank(self, seed: int, sigma: float) -> None:
        size = int(self._frame_bytes * (1.0 + self.params.bank_slack)) + 1
        if self._bank_pos.size != size:
            self._bank_pos = np.empty(size, np.uint8)
            self._bank_neg = np.empty(size, np.uint8)
        fill_noise_banks(self._bank_pos, self._bank_neg, np.random.default_rng(seed), sigma)
        self._bank_seed = seed


BANK_CHUNK = 32768  # values per step of fill_noise_banks: 256 KB of float64 temporaries


def fill_noise_banks(pos: npt.NDArray[np.uint8], neg: npt.NDArray[np.uint8],
                     rng: np.random.Generator, sigma: float) -> None:
    """Fill ``pos`` and ``neg`` with the positive and negative parts of rounded N(0, sigma).

    Drawn chunk by chunk: the whole bank in float64 (four arrays of ~2.8 MB at 320x240) was
    6 MB on every simulated daemon's peak.  ``Generator.normal`` draws every value on its own
    from the bit generator, so consecutive chunks give exactly the values one call gives (a
    test compares them): the simulator stays deterministic per seed.
    """
    size = pos.size
    scratch = np.empty(min(size, BANK_CHUNK), np.float64)
    for start in range(0, size, BANK_CHUNK):
        stop = min(start + BANK_CHUNK, size)
        noise = rng.normal(0.0, sigma, stop - start)
        np.rint(noise, out=noise)
        np.clip(noise, -255, 255, out=noise)
        part = scratch[: stop - start]
        np.copyto(pos[start:stop], np.maximum(noise, 0.0, out=part), casting="unsafe")
        np.negative(noise, out=noise)
        np.copyto(neg[start:stop], np.maximum(noise, 0.0, out=part), casting="unsafe")


def _lit(base: tuple[float, float, float], shade: float,
         gains: tuple[float, float, float]) -> tuple[float, float, float]:
    return (min(base[0] * shade * gains[0], 255.0), min(base[1] * shade * gains[1], 255.0),
            min(base[2] * shade * gains[2], 255.0))


def _clip(poly: list[list[float]], gx: float, gy: float) -> list[list[float]]:
    """Sutherland-Hodgman against the near plane and the four guard-band planes."""
    planes = ((0.0, 0.0, 1.0, -_NEAR_M), (-1.0, 0.0, gx, 0.0), (1.0, 0.0, gx, 0.0),
              (0.0, -1.0, gy, 0.0), (0.0, 1.0, gy, 0.0))
    for a, b, c, d in planes:  # keep a x + b y + c z + d >= 0
        sides = [a * p[0] + b * p[1] + c * p[2] + d for p in poly]
        if min(sides) >= 0.0:
            continue  # wholly on the kept side of this plane
        if max(sides) < 0.0:
            return []
        kept: list[list[float]] = []
        prev, prev_s = poly[-1], sides[-1]
        for cur, cur_s in zip(poly, sides, strict=True):
            if (cur_s >= 0.0) != (prev_s >= 0.0):
                t = prev_s / (prev_s - cur_s)
                kept.append([prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1]),
                             prev[2] + t * (cur[2] - prev[2])])
            if cur_s >= 0.0:
                kept.append(cur)
            prev, prev_s = cur, cur_s
        if len(kept) < 3:
            return []
        poly = kept
    return poly


def _separator(a: list[tuple[float, float]], b: list[tuple[float, float]],
               ) -> tuple[float, float, float] | None:
    """A line ``nx x + ny y = middle`` with footprint ``a`` below it and ``b`` above it.

    For two disjoint convex polygons one of their edges' normals separates them (the
    separating axis theorem); ``None`` if they overlap.
    """
    for poly in (a, b):
        count = len(poly)
        for i in range(count):
            (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % count]
            nx, ny = y1 - y0, x0 - x1
            a_lo = min(x * nx + y * ny for x, y in a)
            a_hi = max(x * nx + y * ny for x, y in a)
            b_lo = min(x * nx + y * ny for x, y in b)
            b_hi = max(x * nx + y * ny for x, y in b)
            if a_hi <= b_lo + 1e-9:
                return nx, ny, (a_hi + b_lo) / 2.0
            if b_hi <= a_lo + 1e-9:
                return -nx, -ny, -(b_hi + a_lo) / 2.0
    return None


def _distance2(footprint: list[tuple[float, float]], eye: tuple[float, float, float]) -> float:
    x = sum(p[0] for p in footprint) / len(footprint)
    y = sum(p[1] for p in footprint) / len(footprint)
    return (x - eye[0]) ** 2 + (y - eye[1]) ** 2


def _splitmix64(value: int) -> int:
    value = (value + 0x9E3779B97F4A7C15) & _MASK64
    value = ((value ^ (value >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    value = ((value ^ (value >> 27)) * 0x94D049BB133111EB) & _MASK64
    return value ^ (value >> 31)
