"""Grid Bayesian filters over the position of objects relative to the robot (paper Fig. 7).

One :class:`PolarBeliefs` holds the beliefs of several objects on one polar grid around the
robot: ``bearing_cell_deg`` sectors times ``range_cells`` rings spaced evenly in log-range
(fine near the robot, where a step forward changes bearings most).  All objects share the
grid and the robot's motion, so every step is one set of numpy operations on a small
(objects, rings, sectors) array, never a Python loop over cells.

Motion (odometry) without numerical blur: moving a belief on a grid by a fraction of a cell
each tick smears it (linear interpolation adds up to a quarter cell of variance per tick, tens
of degrees after a few seconds of driving).  So the grid stays fixed in the robot's frame of
the last *re-gridding*, and the motion since then is kept exactly as a pending rigid
transform: every cell is a point mass whose position in the current robot frame is computed
from it.  Only after ``regrid_mm`` of travel is the belief re-sampled (bilinearly, once) onto
a grid centred on the robot again; turning never re-samples.  The odometry's noise is real
uncertainty: its variance accumulates and is applied as a blur along the sectors (per ring:
a sideways error of d mm is d / r radians of bearing at range r) and across the rings, once
the accumulated spread reaches half a cell.

Measurement: a detection multiplies the belief by a Gaussian in bearing and log-range, mixed
with a floor (an outlier is possible); no detection multiplies the cells the camera sees
(inside the field of view, beyond the nearest floor it sees) by ``1 - detection_probability``
-- negative information: probability mass leaves the field of view.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

import numpy as np

from robotd.config import FilterConfig
from robotd.records import record

if TYPE_CHECKING:  # annotations only: numpy.typing costs ~4 ms at start
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

# Every update mixes this share of a uniform belief back in, so that no cell underflows to
# zero (a belief must be able to recover from a wrong odometry step or a moved object).
_UNIFORM_MIX = 1e-4
# Accumulated odometry spread (in cells, standard deviation) at which it is applied as a blur.
_BLUR_AT_CELLS = 0.5


@record(frozen=True, slots=True)
class Measurement:
    """What one object's detection says, in the robot body frame."""

    bearing_deg: float
    distance_m: float
    confidence: float


@record(frozen=True, slots=True)
class Readout:
    """The estimates of one object read from its belief."""

    bearing_deg: float  # most likely bearing (weighted mean around the peak)
    certainty: float  # mass within known_window_deg of the peak
    distance_m: float  # log-mean range of the mass near the most likely bearing
    band_masses: tuple[float, ...]  # distance band masses, given the bearing


class PolarBeliefs:
    """``count`` grid Bayesian filters on one polar grid, moved and updated together.

    ``p`` is (count, rings * sectors): ring-major, so ``p.reshape(count, rings, sectors)``
    is the polar picture.  The per-tick work is a handful of numpy calls on it; the cells'
    current directions sit in one (cells, features) matrix so that every readout (mean
    direction, range, band masses, total) is a single matrix product.
    """

    def __init__(self, config: FilterConfig, count: int) -> None:
        if count < 1:
            raise ValueError("need at least one object")
        self.config = config
        self.count = count
        self.cell_deg = config.bearing_cell_deg
        self.sectors = round(360.0 / self.cell_deg)
        self.rings = config.range_cells
        self.cells = self.rings * self.sectors
        self._zero_sector = self.sectors // 2  # sector j has its centre at (j - zero) * cell
        self.bearing_centres_deg: FloatArray = np.asarray(
            (np.arange(self.sectors) - self._zero_sector) * self.cell_deg, dtype=np.float64)
        ring_edges = np.geomspace(config.range_min_m, config.range_max_m, self.rings + 1)
        self.ring_centres_m: FloatArray = np.asarray(np.sqrt(ring_edges[:-1] * ring_edges[1:]),
                                                     dtype=np.float64)
        self._log_r0 = math.log(float(self.ring_centres_m[0]))
        self._dlog = math.log(float(self.ring_centres_m[1] / self.ring_centres_m[0]))
        beta = np.radians(self.bearing_centres_deg)
        self._cos_b = np.cos(beta)
        self._sin_b = np.sin(beta)
        r = self.ring_centres_m[:, None]
        self._gx: FloatArray = np.ravel(r * self._cos_b[None, :])
        self._gy: FloatArray = np.ravel(r * self._sin_b[None, :])
        self._gxy: FloatArray = np.stack([self._gx, self._gy])  # (2, cells)
        self._log_rings: FloatArray = np.repeat(np.log(self.ring_centres_m), self.sectors)
        self._offsets = (np.arange(count) * self.cells)[:, None]  # bincount per object
        self._offsets_b = (np.arange(count) * self.sectors)[:, None]
        window = round(config.known_window_deg / self.cell_deg)
        # Circulant box: (marginal @ box)[c] = mass within `window` sectors of sector c.
        diff = (np.arange(self.sectors)[:, None] - np.arange(self.sectors)[None, :]) % self.sectors
        self._box: FloatArray = (np.minimum(diff, self.sectors - diff) <= window).astype(
            np.float64)
        self._band_edges_log = np.log(np.asarray(config.distance_band_edges_m, dtype=np.float64))
        self._bands = len(config.distance_band_edges_m) + 1
        self._cos_window = math.cos(math.radians(config.known_window_deg))
        self._cos_wide = math.cos(math.radians(min(1.5 * config.known_window_deg, 180.0)))
        # Measurement model, per detection of confidence c (see update): a Gaussian in
        # bearing and log-range whose variances are the configured ones over c (a small or
        # border-cut blob is a less precise measurement), widened by a cell's own extent (a
        # uniform cell of width w has variance w^2 / 12: the likelihood is evaluated at cell
        # centres, and a measurement sharper than the grid must still land on its cells),
        # mixed with an outlier: p(z | x) = (1 - e) N(z; x) + e U(z), U uniform over the
        # measurement space (all bearings, the grid's log-range span).
        self._var_bearing = math.radians(config.detection_sigma_deg) ** 2
        self._var_bearing_cell = math.radians(self.cell_deg) ** 2 / 12.0
        self._var_range = config.detection_range_sigma ** 2
        self._var_range_cell = self._dlog ** 2 / 12.0
        self._log_span = math.log(config.range_max_m / config.range_min_m)
        self.p: FloatArray = np.empty((count, self.cells))
        # Rows: cos, sin, log-range, its square, ones, one row per distance band.
        self._features: FloatArray = np.empty((5 + self._bands, self.cells))
        self._features[4] = 1.0
        self._directions = self._features[:2]  # (2, cells) views of the rows
        # The cells in the current robot frame as (x, y, r^2, 1) rows: the view's test from a
        # camera ahead of the centre is one product of these (see _visibility).
        self._cartesian: FloatArray = np.empty((4, self.cells))
        self._cartesian[3] = 1.0
        self._r_cells: FloatArray = np.repeat(self.ring_centres_m, self.sectors)
        self._r2_cells: FloatArray = self._r_cells ** 2
        self._log_r = self._features[2]
        self._quadratic = self._features[:5]
        self.reset()

    # --- state -----------------------------------------------------------------------------

    def reset(self, index: int | None = None) -> None:
        """Forget everything about one object (or all): a uniform belief."""
        uniform = 1.0 / self.cells
        if index is None:
            self.p.fill(uniform)
            self._theta_deg = 0.0  # current robot heading in the grid frame
            self._tx_m = self._ty_m = 0.0  # current robot position in the grid frame
            self._var_heading_deg2 = 0.0  # pending: uniform bearing spread
            self._var_shift_m2 = 0.0  # pending: a position error, spread d / r per ring
            self._var_log_range = 0.0  # pending: a relative range spread
            self._frame_valid = False
        else:
            self.p[index].fill(uniform)
        self._readout: list[Readout] | None = None

    # --- motion ----------------------------------------------------------------------------

    def predict(self, d_forward_mm: float, d_left_mm: float, d_theta_deg: float) -> None:
        """The robot moved (in its frame at the start of the step) and turned."""
        if not (math.isfinite(d_forward_mm) and math.isfinite(d_left_mm)
                and math.isfinite(d_theta_deg)):
            raise ValueError("odometry steps must be finite numbers")
        if d_forward_mm == 0.0 and d_left_mm == 0.0 and d_theta_deg == 0.0:
            return
        cfg = self.config
        heading = math.radians(self._theta_deg)
        df, dl = d_forward_mm / 1000.0, d_left_mm / 1000.0
        self._tx_m += df * math.cos(heading) - dl * math.sin(heading)
        self._ty_m += df * math.sin(heading) + dl * math.cos(heading)
        self._theta_deg = (self._theta_deg + d_theta_deg + 180.0) % 360.0 - 180.0
        travel_m = math.hypot(df, dl)
        self._var_heading_deg2 += ((cfg.turn_noise * d_theta_deg) ** 2
                                   + (cfg.drift_deg_per_m * travel_m) ** 2)
        self._var_shift_m2 += (cfg.travel_noise * travel_m) ** 2
        self._frame_valid = False
        self._readout = None
        if self._pending_blur_cells() >= _BLUR_AT_CELLS:
            self._apply_blur()
        if math.hypot(self._tx_m, self._ty_m) * 1000.0 >= cfg.regrid_mm:
            self._apply_blur()
            self._regrid()

    def _pending_blur_cells(self) -> float:
        # The innermost ring spreads fastest (a shift is largest relative to its range).
        r0 = float(self.ring_centres_m[0])
        shift_deg = math.degrees(math.sqrt(self._var_shift_m2) / r0)
        bearing = math.hypot(math.sqrt(self._var_heading_deg2), shift_deg) / self.cell_deg
        log_range = math.sqrt(self._var_shift_m2 / r0 ** 2 + self._var_log_range) / self._dlog
        return max(bearing, log_range)

    def _apply_blur(self) -> None:
        """Apply the accumulated noise: a blur along the sectors and across the rings."""
        if self._var_heading_deg2 == 0.0 and self._var_shift_m2 == 0.0 and (
                self._var_log_range == 0.0):
            return
        polar = self.p.reshape(self.count, self.rings, self.sectors)
        # Per ring: a sideways error of d metres is d / r radians of bearing.
        shift_deg2 = self._var_shift_m2 / self.ring_centres_m ** 2 * (180.0 / math.pi) ** 2
        sigma = np.sqrt(self._var_heading_deg2 + shift_deg2) / self.cell_deg
        freq = np.arange(self.sectors // 2 + 1)
        # A Gaussian blur along the (circular) sectors is a product in the Fourier domain.
        transfer = np.exp(-2.0 * (math.pi * sigma[:, None] * freq[None, :] / self.sectors) ** 2)
        polar = np.fft.irfft(np.fft.rfft(polar, axis=2) * transfer, n=self.sectors, axis=2)
        # Across rings: a relative range error; rings are even in log-range, so sigma / r.
        sigma_rings = np.sqrt(self._var_shift_m2 / self.ring_centres_m ** 2
                              + self._var_log_range) / self._dlog
        if float(sigma_rings.max()) > 0.05:
            index = np.arange(self.rings, dtype=np.float64)
            spread = np.maximum(sigma_rings, 1e-3)[:, None]
            kernel = np.exp(-0.5 * ((index[None, :] - index[:, None]) / spread) ** 2)
            kernel /= kernel.sum(axis=1, keepdims=True)  # from ring s to ring d, mass kept
            # polar[k, d, b] = sum_s kernel[s, d] polar[k, s, b]: a stacked matmul (BLAS),
            # ~15x faster here than the same sum as an einsum.
            polar = np.matmul(kernel.T, polar)
        self.p = np.ascontiguousarray(np.maximum(polar, 0.0).reshape(self.count, self.cells))
        self._var_heading_deg2 = 0.0
        self._var_shift_m2 = 0.0
        self._var_log_range = 0.0

    def _regrid(self) -> None:
        """Re-sample the belief on a grid centred on the robot (orientation unchanged)."""
        x = self._gx - self._tx_m
        y = self._gy - self._ty_m
        fb = np.degrees(np.arctan2(y, x)) / self.cell_deg + self._zero_sector
        j0f = np.floor(fb)
        a = fb - j0f
        # np.intp, not int64: bincount refuses int64 indices on the robot's 32-bit i386.
        j0 = j0f.astype(np.intp) % self.sectors
        j1 = (j0 + 1) % self.sectors
        log_r = np.log(np.maximum(np.hypot(x, y), 1e-6))
        fr = np.clip((log_r - self._log_r0) / self._dlog, 0.0, self.rings - 1.0)
        i0 = np.minimum(np.floor(fr).astype(np.intp), self.rings - 2)
        b = fr - i0
        i1 = i0 + 1
        idx = np.stack([i0 * self.sectors + j0, i0 * self.sectors + j1,
                        i1 * self.sectors + j0, i1 * self.sectors + j1])
        w = np.stack([(1 - b) * (1 - a), (1 - b) * a, b * (1 - a), b * a])
        targets = idx[None, :, :] + self._offsets[:, :, None]
        moved = np.bincount(targets.ravel(), weights=(self.p[:, None, :] * w[None]).ravel(),
                            minlength=self.count * self.cells)
        self.p = moved.astype(np.float64, copy=False).reshape(self.count, self.cells)
        self._tx_m = self._ty_m = 0.0
        self._frame_valid = False

    # --- where the cells are now -------------------------------------------------------------

    def _frame(self) -> None:
        """Each cell's direction and log-range in the current robot frame (cached).

        Kept as the rows of ``_features`` (cos, sin, log-range, its square, ones, one row per
        distance band), so that a belief times its transpose sums everything the readouts
        need, and directions as (cos, sin) pairs so that angle differences need no modulo.
        """
        if self._frame_valid:
            return
        theta = math.radians(self._theta_deg)
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        features, cart = self._features, self._cartesian
        cos, sin, log_r = features[0], features[1], features[2]
        if self._tx_m == 0.0 and self._ty_m == 0.0:
            cos.reshape(self.rings, self.sectors)[:] = self._cos_b * cos_t + self._sin_b * sin_t
            sin.reshape(self.rings, self.sectors)[:] = self._sin_b * cos_t - self._cos_b * sin_t
            log_r[:] = self._log_rings
            np.multiply(features[:2], self._r_cells, out=cart[:2])
            cart[2] = self._r2_cells
        else:
            # Few numpy calls (each costs more than its arithmetic on this many cells).
            xy = self._gxy - np.array([[self._tx_m], [self._ty_m]])
            r2 = cart[2]
            np.einsum("ij,ij->j", xy, xy, out=r2)
            np.maximum(r2, 1e-12, out=r2)
            turn = np.array([[cos_t, sin_t], [-sin_t, cos_t]])  # rotate by -theta
            np.matmul(turn, xy, out=cart[:2])
            np.multiply(cart[:2], r2 ** -0.5, out=features[:2])
            np.log(r2, out=log_r)
            log_r *= 0.5
        np.multiply(log_r, log_r, out=features[3])
        # Distance band rows: 1 where the cell's range is in the band.
        at_least = log_r[None, :] >= self._band_edges_log[:, None]  # (edges, cells)
        bands = features[5:5 + self._bands]
        bands[0] = 1.0
        bands[1:] = at_least
        bands[:-1] -= at_least
        self._frame_valid = True

    def cell_bearings_deg(self) -> FloatArray:
        """Each cell's bearing in the current robot frame (cells,), degrees."""
        self._frame()
        return np.asarray(np.degrees(np.arctan2(self._directions[1], self._directions[0])),
                          dtype=np.float64)

    def cell_log_ranges(self) -> FloatArray:
        """Each cell's log(range / m) in the current robot frame (cells,)."""
        self._frame()
        return np.asarray(self._log_r, dtype=np.float64)

    # --- measurement -------------------------------------------------------------------------

    def update(self, measurements: list[Measurement | None], *, fov_centre_deg: float,
               hfov_deg: float, nearest_visible_m: float | None,
               camera_forward_m: float = 0.0) -> None:
        """One frame: a measurement per object, or ``None`` (negative information)."""
        if len(measurements) != self.count:
            raise ValueError(f"need {self.count} measurements, got {len(measurements)}")
        cfg = self.config
        self._add_process_noise()
        self._frame()
        factor: FloatArray | None = None
        if any(m is not None for m in measurements):
            # All objects at once with per-object coefficients: L = w G + floor, G the
            # measurement's Gaussian scaled to peak 1 (see __init__); objects without a
            # detection get w = 0, floor = 1 here and their rows are replaced below.
            #   log G = kappa (u . d - 1) - k_r (log r - log m)^2
            #         = [kappa ux, kappa uy, 2 k_r log m, -k_r, -kappa - k_r log m^2]
            #           . [cos, sin, log r, log r^2, 1]    (one matrix product for all objects)
            # The weight 1 - e rides in the exponent's constant (no detection: exp(-inf) = 0).
            rows, floors = [], []
            outlier = cfg.outlier_probability
            log_weight = math.log(1.0 - outlier)
            for m in measurements:
                if m is None:
                    rows.append((0.0, 0.0, 0.0, 0.0, -800.0))
                    floors.append(1.0)
                    continue
                if not (math.isfinite(m.bearing_deg) and math.isfinite(m.distance_m)
                        and math.isfinite(m.confidence)):
                    # A garbage detection says nothing (one NaN would poison every cell
                    # for good): a factor of 1, this object's belief left as it was.
                    rows.append((0.0, 0.0, 0.0, 0.0, 0.0))
                    floors.append(0.0)
                    continue
                c = min(max(m.confidence, 1e-3), 1.0)
                var_b = self._var_bearing / c + self._var_bearing_cell
                var_r = self._var_range / c + self._var_range_cell
                kappa = 1.0 / var_b  # von Mises ~ Gaussian of that variance
                k_r = 0.5 / var_r
                angle = math.radians(m.bearing_deg)
                log_m = math.log(max(m.distance_m, 1e-3))
                rows.append((kappa * math.cos(angle), kappa * math.sin(angle), 2.0 * k_r * log_m,
                             -k_r, -kappa - k_r * log_m * log_m + log_weight))
                # Divided by N's peak density 1 / (2 pi sigma_b sigma_r), U is this ratio.
                floors.append(outlier * math.sqrt(var_b * var_r) / self._log_span)
            factor = np.array(rows) @ self._quadratic
            np.exp(factor, out=factor)
            factor += np.array(floors)[:, None]
        unseen = [k for k, m in enumerate(measurements) if m is None]
        if unseen:
            negative = 1.0 - cfg.detection_probability * self._visibility(
                fov_centre_deg, hfov_deg, nearest_visible_m, camera_forward_m)
            if factor is None:
                self.p *= negative
            else:
                factor[unseen] = negative
        if factor is not None:
            self.p *= factor
        total = self.p.sum(axis=1, keepdims=True)
        if not np.isfinite(total).all() or not (total > 0.0).all():
            # Defence in depth (a non-finite or vanished belief never recovers by updates):
            # such an object starts afresh, the others are normalised as usual.
            bad = ~(np.isfinite(total[:, 0]) & (total[:, 0] > 0.0))
            self.p[bad] = 1.0 / self.cells
            total[bad] = 1.0
        total *= 1.0 / (1.0 - _UNIFORM_MIX)
        self.p /= total
        self.p += _UNIFORM_MIX / self.cells
        self._readout = None

    def _add_process_noise(self) -> None:
        """One frame's process noise, pending like the odometry's (applied at half a cell).

        Applied lazily the belief can get sharper than its steady state for a few frames
        between two blurs, but never so sharp that a detection a cell away cannot move it.
        """
        cfg = self.config
        self._var_heading_deg2 += cfg.process_noise_deg ** 2
        self._var_log_range += cfg.process_noise_range ** 2
        if self._pending_blur_cells() >= _BLUR_AT_CELLS:
            self._apply_blur()

    def _visibility(self, centre_deg: float, hfov_deg: float, nearest_m: float | None,
                    forward_m: float) -> FloatArray:
        """How much each cell is inside the view (0..1, a one-cell ramp at the edges)."""
        centre = math.radians(centre_deg)
        u0, u1 = math.cos(centre), math.sin(centre)
        half = math.radians(hfov_deg / 2.0)
        ramp = math.radians(self.cell_deg / 2.0)
        lo, hi = math.cos(min(half + ramp, math.pi)), math.cos(max(half - ramp, 0.0))
        if forward_m:
            # The camera sits forward_m ahead of the robot's centre (bearings from there differ
            # nearby): the cell at (x, y) is at (x - f, y) from it, so the cosine of its angle
            # off the view's centre u is (u0 x + u1 y - f u0) / sqrt(r^2 - 2 f x + f^2), both
            # terms one product of the (x, y, r^2, 1) rows.
            coefficients = np.array([[u0, u1, 0.0, -forward_m * u0],
                                     [-2.0 * forward_m, 0.0, 1.0, forward_m * forward_m]])
            cos_off, scratch = coefficients @ self._cartesian
            np.maximum(scratch, 1e-12, out=scratch)
            np.sqrt(scratch, out=scratch)
            cos_off /= scratch
        else:
            cos_off = np.array([u0, u1]) @ self._directions
            scratch = np.empty_like(cos_off)
        cos_off -= lo
        cos_off *= 1.0 / max(hi - lo, 1e-9)
        inside = np.clip(cos_off, 0.0, 1.0, out=cos_off)
        if nearest_m is not None and nearest_m > 0:
            # Beyond the nearest floor the camera sees, with a one-ring ramp (in log-range).
            np.multiply(self._log_r, 1.0 / self._dlog, out=scratch)
            scratch += 0.5 - math.log(nearest_m) / self._dlog
            inside *= np.clip(scratch, 0.0, 1.0, out=scratch)
        return cast("FloatArray", inside)

    # --- reading the beliefs ----------------------------------------------------------------

    def bearing_marginals(self) -> FloatArray:
        """(objects, sectors): each belief's bearing distribution in the current robot frame.

        Each cell's mass is split linearly between the two sectors its bearing falls between,
        which keeps the mean bearing exact whatever the pending motion.  (For telemetry: a
        few tens of microseconds.)
        """
        self._frame()
        fb = np.arctan2(self._directions[1], self._directions[0])
        fb *= 180.0 / math.pi / self.cell_deg
        fb += self._zero_sector
        j0f = np.floor(fb)
        fb -= j0f  # now the share of the upper sector
        j0 = j0f.astype(np.intp)
        j0 %= self.sectors
        index = (j0[None, :] + self._offsets_b).ravel()
        upper = self.p * fb
        lower = self.p - upper
        size = self.count * self.sectors
        marginal = np.bincount(index, weights=lower.ravel(), minlength=size).reshape(
            self.count, self.sectors)
        spill = np.bincount(index, weights=upper.ravel(), minlength=size).reshape(
            self.count, self.sectors)
        marginal[:, 1:] += spill[:, :-1]  # sector j's upper share goes to j + 1 ...
        marginal[:, 0] += spill[:, -1]  # ... and the last sector's round to the first
        return cast("FloatArray", marginal)

    def readouts(self) -> list[Readout]:
        """Most likely bearing, certainty and distance of every object (cached).

        The peak is the sector whose window (``known_window_deg`` either side) holds the most
        mass, found on the grid's own sectors (window sums of the ring-summed belief, turned
        by the pending rotation), refined once by the mean direction of the cells within 1.5
        windows of it; the cells whose exact current direction lies within one window of
        that give, in one matrix product, the certainty (their mass), the most likely bearing
        (their mean direction), the distance (their mean log-range) and the band masses.
        """
        if self._readout is not None:
            return self._readout
        self._frame()
        polar = self.p.reshape(self.count, self.rings, self.sectors)
        peak = np.argmax(polar.sum(axis=1) @ self._box, axis=1)
        units = []
        for j in peak.tolist():
            angle = math.radians((j - self._zero_sector) * self.cell_deg - self._theta_deg)
            units.append((math.cos(angle), math.sin(angle)))
        # The grid's sectors ignore a pending translation (up to regrid_mm), which near the
        # robot turns bearings a lot: first the mean direction within 1.5 windows ...
        near = np.array(units) @ self._directions >= self._cos_wide
        mean = (self.p * near) @ self._directions.T
        units = [(c / h, s / h) if (h := math.hypot(c, s)) > 0 else (1.0, 0.0)
                 for c, s in mean.tolist()]
        # ... then everything within one window of that.
        sums = (self.p * (np.array(units) @ self._directions >= self._cos_window)
                ) @ self._features.T
        best = np.arctan2(sums[:, 1], sums[:, 0])
        total = np.maximum(sums[:, 4], 1e-300)
        log_r = sums[:, 2] / total
        bands = sums[:, 5:5 + self._bands] / total[:, None]
        best_deg = np.degrees(best).tolist()
        certainty = sums[:, 4].tolist()
        distance = np.exp(log_r).tolist()
        band_rows = bands.tolist()
        self._readout = [Readout(best_deg[k], certainty[k], distance[k], tuple(band_rows[k]))
                         for k in range(self.count)]
        return self._readout
