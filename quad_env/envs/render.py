"""The env's 3D view of the vehicle, its path and the reference, rasterised with NumPy and PIL.

A frame is an orthographic projection of the flight box (each axis its own range, at least 1 m
across, so a flat or thin path stays visible) seen from ``ELEVATION_DEG`` / ``AZIMUTH_DEG``:
the box's edges with the range of each axis, the reference path (grey), the path flown so far
(blue), the reference now (red dot) and the vehicle as its two arms (the front arm red) and its
thrust axis (green).  No matplotlib per frame: a frame costs a few milliseconds, so a recorder
such as gymnasium's ``RecordVideo`` can keep up with the env (it needs moviepy: ``pip install -e
".[video]"``).  ``human`` mode shows the same frames in a matplotlib window; where matplotlib
cannot open one (no display), it warns once and shows nothing.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from PIL import Image, ImageDraw, ImageFont

ELEVATION_DEG = 25.0
AZIMUTH_DEG = -60.0
#: the box's proportions on screen (x, y, z), as matplotlib's 3D axes draw them
BOX_ASPECT = np.array([1.0, 1.0, 0.75])
MIN_HALF_SPAN = 0.5  # m: every axis spans at least 1 m
PATH = (31, 78, 156)
REFERENCE = (150, 150, 150)
TARGET = (214, 39, 40)
FRONT_ARM = (214, 39, 40)
ARM = (0, 0, 0)
THRUST = (44, 160, 44)
BOX = (200, 200, 200)
TEXT = (40, 40, 40)
# the 12 edges of the unit cube, as pairs of corner indices (corner k has bits x, y, z)
_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
_CORNERS = np.array([[(k >> 0) & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], dtype=float) * 2.0 - 1.0


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """The body-to-earth rotation R of Eq. 1 (Z-Y-X Euler angles)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])  # fmt: skip


def view_basis(elevation_deg: float = ELEVATION_DEG, azimuth_deg: float = AZIMUTH_DEG) -> np.ndarray:
    """(2, 3): the screen's right and up directions in box coordinates (an orthographic view)."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    right = [-math.sin(a), math.cos(a), 0.0]
    up = [-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)]
    return np.array([right, up])


def _font(size: int):
    try:
        return ImageFont.load_default(size)
    except TypeError:  # Pillow < 10.1: one bitmap size
        return ImageFont.load_default()


class FlightRenderer:
    """Draws frames of one flight: ``draw`` returns an RGB array (height, width, 3) of uint8;
    ``human`` also shows it in a matplotlib window."""

    def __init__(self, human: bool = False, width: int = 640, height: int = 480) -> None:
        self.human = human
        self.width, self.height = int(width), int(height)
        self._basis = view_basis()
        self._font = _font(13)
        self._small = _font(11)
        # the drawing area below the title and legend, and the scale that fits the box in it
        corners = (_CORNERS * BOX_ASPECT) @ self._basis.T
        span = corners.max(axis=0) - corners.min(axis=0)
        top, margin = 56, 28
        self._scale = min((self.width - 2 * margin) / span[0], (self.height - top - margin) / span[1])
        self._centre = np.array([self.width / 2, top + (self.height - top - margin) / 2])
        self._shift = -(corners.max(axis=0) + corners.min(axis=0)) / 2
        self._window = None
        self._static: tuple | None = None  # (key, image) of the last static layer, see _background
        # the edges that carry the axis labels: for x and y the floor edge lowest in
        # the frame, for z the vertical edge furthest left
        self._label_edges = []
        for axis in range(3):
            edges = [(a, b) for a, b in _EDGES if (a ^ b) == 1 << axis and (axis == 2 or not (a >> 2) & 1)]
            if axis < 2:
                self._label_edges.append(min(edges, key=lambda e: corners[e[0], 1] + corners[e[1], 1]))
            else:
                self._label_edges.append(min(edges, key=lambda e: corners[e[0], 0]))

    def _project(self, box_points: np.ndarray) -> np.ndarray:
        """(K, 3) points in box coordinates ([-1, 1] per axis) to (K, 2) pixel coordinates."""
        uv = (box_points * BOX_ASPECT) @ self._basis.T + self._shift
        return np.column_stack([self._centre[0] + self._scale * uv[:, 0], self._centre[1] - self._scale * uv[:, 1]])

    def draw(self, trace: np.ndarray, ref_path: np.ndarray, target: np.ndarray, t: float, title: str) -> np.ndarray:
        """``trace`` (K, 12) states so far, ``ref_path`` (M, 3) the reference, ``target`` (3,) now."""
        pos = np.asarray(trace, dtype=float)[:, [6, 8, 10]]
        ref_path = np.asarray(ref_path, dtype=float)
        target = np.asarray(target, dtype=float)
        pts = np.vstack([ref_path, pos, target[None]])
        pts = pts[np.isfinite(pts).all(axis=1)]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        mid = (lo + hi) / 2
        half = np.maximum((hi - lo) / 2 * 1.15, MIN_HALF_SPAN)  # each axis its own range: a thin helix stays visible

        image = self._background(mid, half, ref_path).copy()
        d = ImageDraw.Draw(image)
        finite = pos[np.isfinite(pos).all(axis=1)]
        if len(finite) > 1:
            d.line(self._polyline((finite - mid) / half), fill=PATH, width=2)
        tx, ty = self._project(((target - mid) / half)[None])[0]
        d.ellipse([tx - 4, ty - 4, tx + 4, ty + 4], fill=TARGET)
        x = np.asarray(trace[-1], dtype=float)
        if len(finite) and np.all(np.isfinite(x[[0, 2, 4]])):
            # the vehicle at a size readable in this view: arm 1-3 along body x (front red), arm
            # 2-4 along body y, the thrust axis green; 0.12 of the box on every axis
            r = rotation(x[0], x[2], x[4])
            c = (finite[-1] - mid) / half
            for k, colour in ((1, ARM), (0, FRONT_ARM)):
                arm = r[:, k] * 0.12
                d.line(self._polyline(np.stack([c - arm, c + arm])), fill=colour, width=4)
            d.line(self._polyline(np.stack([c, c + r[:, 2] * 0.12])), fill=THRUST, width=2)
        d.text((10, 6), f"{title}   t = {t:5.2f} s", fill=TEXT, font=self._font)
        frame = np.array(image)  # (a writeable copy: the caller may annotate it)
        if self.human:
            self._show(frame)
        return frame

    def _polyline(self, box_points: np.ndarray) -> list[float]:
        """Pixel coordinates [x0, y0, x1, y1, ...] of a path in box coordinates, without the points
        that stay on the pixel of the point before (a 60 s path at 100 Hz has a few hundred pixels)."""
        xy = self._project(box_points)
        if len(xy) > 2:
            cell = np.round(xy)
            keep = np.empty(len(xy), dtype=bool)
            keep[0] = keep[-1] = True
            keep[1:-1] = np.any(cell[1:-1] != cell[:-2], axis=1)
            xy = xy[keep]
        return xy.ravel().tolist()

    def _background(self, mid: np.ndarray, half: np.ndarray, ref_path: np.ndarray) -> Image.Image:
        """The frame's static layer for these axis limits: box, axis labels, legend, reference path
        (drawn again only when the limits or the reference change)."""
        key = (mid.tobytes(), half.tobytes(), ref_path.shape, ref_path.tobytes())
        if self._static is not None and self._static[0] == key:
            return self._static[1]
        image = Image.new("RGB", (self.width, self.height), (255, 255, 255))
        d = ImageDraw.Draw(image)
        corners = self._project(_CORNERS)
        for a, b in _EDGES:
            d.line([tuple(corners[a]), tuple(corners[b])], fill=BOX, width=1)
        self._axis_labels(d, corners, mid, half)
        ok = ref_path[np.isfinite(ref_path).all(axis=1)]
        if len(ok) > 1:
            d.line(self._polyline((ok - mid) / half), fill=REFERENCE, width=1)
        self._legend(d)
        self._static = (key, image)
        return image

    def _axis_labels(self, d: ImageDraw.ImageDraw, corners: np.ndarray, mid: np.ndarray, half: np.ndarray) -> None:
        """Each axis's name and range beside its front edge (see _label_edges), outside the box."""
        centre = corners.mean(axis=0)
        for axis, (a, b) in enumerate(self._label_edges):
            m = (corners[a] + corners[b]) / 2
            out = m - centre
            out = out / max(float(np.hypot(*out)), 1e-9)
            text = f"{'xyz'[axis]} (m): {mid[axis] - half[axis]:.2f} .. {mid[axis] + half[axis]:.2f}"
            width = d.textlength(text, font=self._small)
            # anchored on the side facing away from the box
            px = m[0] + 10 * out[0] - (width if out[0] < 0 else 0) * (1.0 if abs(out[0]) > 0.3 else 0.5)
            py = m[1] + 10 * out[1] - (12 if out[1] < 0 else 0)
            d.text((px, py), text, fill=TEXT, font=self._small)

    def _legend(self, d: ImageDraw.ImageDraw) -> None:
        x, y = 10, 28
        for label, colour, width in (("reference", REFERENCE, 1), ("path", PATH, 2), ("reference now", TARGET, 0)):
            if width:
                d.line([(x, y + 7), (x + 22, y + 7)], fill=colour, width=width)
            else:
                d.ellipse([x + 7, y + 3, x + 15, y + 11], fill=colour)
            d.text((x + 28, y), label, fill=TEXT, font=self._small)
            x += 40 + int(d.textlength(label, font=self._small))

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib
        import matplotlib.pyplot as plt

        if self._window is False:  # (no display: warned once, nothing to show)
            return
        if self._window is None:
            fig = plt.figure(figsize=(self.width / 100, self.height / 100), dpi=100)
            if getattr(fig.canvas, "required_interactive_framework", None) is None:
                plt.close(fig)
                self._window = False
                warnings.warn(f"render_mode='human' shows the frames in a matplotlib window, but matplotlib's backend "
                              f"{matplotlib.get_backend()!r} cannot open one (no display here, or MPLBACKEND says so): "
                              "nothing is shown. Use render_mode='rgb_array' (gymnasium's RecordVideo writes the "
                              "frames to a video), or run where a display is.", UserWarning, stacklevel=4)
                return
            ax = fig.add_axes([0, 0, 1, 1])
            ax.axis("off")
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        if self._window:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
