"""A matplotlib 3D view of the vehicle, its path and the reference (the env's render modes)."""

from __future__ import annotations

import numpy as np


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


class FlightRenderer:
    """Draws frames of one flight; ``human`` shows them in a window, else returns RGB arrays."""

    def __init__(self, human: bool = False, size: tuple[float, float] = (6.4, 4.8), dpi: int = 100) -> None:
        self.human = human
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=size, dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")

    def draw(self, trace: np.ndarray, ref_path: np.ndarray, target: np.ndarray, t: float, title: str) -> np.ndarray:
        """``trace`` (K, 12) states so far, ``ref_path`` (M, 3) the reference, ``target`` (3,) now."""
        ax = self.ax
        ax.cla()
        pos = trace[:, [6, 8, 10]]
        ax.plot(ref_path[:, 0], ref_path[:, 1], ref_path[:, 2], "--", color="0.5", lw=1.0, label="reference")
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="tab:blue", lw=1.5, label="path")
        ax.scatter(*target, color="tab:red", s=20, label="reference now")
        pts = np.vstack([ref_path, pos])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        mid = (lo + hi) / 2
        half = np.maximum((hi - lo) / 2 * 1.15, 0.5)  # each axis its own range: a thin helix stays visible
        ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
        ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
        ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
        # the vehicle, drawn at a size readable in this view: arm 1-3 along body x (front red),
        # arm 2-4 along body y, the thrust axis green
        x = trace[-1]
        r = rotation(x[0], x[2], x[4])
        c = pos[-1]
        arm = 0.12 * half  # per-axis scale, so the cross looks the same size on every axis
        for k, colour in ((0, "tab:red"), (1, "k")):
            axis = r[:, k] * arm
            ax.plot(*np.stack([c - axis, c + axis]).T, color=colour, lw=2.5)
        ax.plot(*np.stack([c, c + r[:, 2] * arm]).T, color="tab:green", lw=1.5)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(f"{title}   t = {t:5.2f} s", fontsize=10)
        ax.legend(loc="upper left", fontsize=7)
        if self.human:
            self._plt.pause(0.001)
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3]
        return frame.copy()

    def close(self) -> None:
        if self.human:
            self._plt.close(self.fig)
