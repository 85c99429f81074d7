"""Drawing of an episode as an RGB array, with numpy only: the soil (in scraping
scenarios), the task line, the boom, arm and bucket, and the tooth tip's trace."""

from __future__ import annotations

import numpy as np

WIDTH, HEIGHT = 640, 400
# The view, in the machine frame (x forward, y up, boom foot pin at the origin), m.
X_RANGE = (-1.0, 11.0)
_SKY = (236, 242, 248)
_SOIL = (176, 141, 96)
_LINE = (40, 90, 200)
_LINKS = ((230, 160, 30), (215, 135, 20), (120, 120, 120))
_PIN = (30, 30, 30)
_TRACE = (200, 40, 40)


class Canvas:
    """An RGB image with a world-to-pixel transform (uniform scale, y up)."""

    def __init__(self, center_y: float, width: int = WIDTH, height: int = HEIGHT):
        self.w, self.h = width, height
        self.scale = width / (X_RANGE[1] - X_RANGE[0])
        self.x0 = X_RANGE[0]
        self.y_top = center_y + 0.5 * height / self.scale
        self.img = np.empty((height, width, 3), dtype=np.uint8)
        self.img[:] = _SKY
        ys, xs = np.mgrid[0:height, 0:width]
        self._px = xs + 0.5
        self._py = ys + 0.5

    def to_px(self, p) -> tuple[float, float]:
        return (p[0] - self.x0) * self.scale, (self.y_top - p[1]) * self.scale

    def fill_below(self, a, b, color) -> None:
        """Fills everything below the line through world points ``a`` and ``b``."""
        (ax, ay), (bx, by) = self.to_px(a), self.to_px(b)
        if abs(bx - ax) < 1e-9:
            return
        y_line = ay + (self._px - ax) * (by - ay) / (bx - ax)
        self.img[self._py > y_line] = color

    def segment(self, a, b, width_px: float, color) -> None:
        """A thick segment between world points ``a`` and ``b``."""
        (ax, ay), (bx, by) = self.to_px(a), self.to_px(b)
        r = 0.5 * width_px
        x_lo, x_hi = int(max(0, min(ax, bx) - r - 1)), int(min(self.w, max(ax, bx) + r + 2))
        y_lo, y_hi = int(max(0, min(ay, by) - r - 1)), int(min(self.h, max(ay, by) + r + 2))
        if x_lo >= x_hi or y_lo >= y_hi:
            return
        px, py = self._px[y_lo:y_hi, x_lo:x_hi], self._py[y_lo:y_hi, x_lo:x_hi]
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / ll, 0.0, 1.0) if ll > 0 else 0.0
        d2 = (px - ax - t * dx) ** 2 + (py - ay - t * dy) ** 2
        self.img[y_lo:y_hi, x_lo:x_hi][d2 <= r * r] = color

    def dot(self, p, radius_px: float, color) -> None:
        self.segment(p, p, 2 * radius_px, color)


def draw(task: dict, pins: np.ndarray, trace: list[tuple[float, float]]) -> np.ndarray:
    """The frame: ``task`` is the episode's ``TaskInfo``, ``pins`` the arm pin, bucket pin
    and tooth tip (6 values, m), ``trace`` the tip positions so far."""
    a, b = task["line_start_m"], task["line_end_m"]
    c = Canvas(center_y=0.5 * (a[1] + b[1]) + 2.0)
    # Extend the surface across the view.
    d = np.subtract(b, a)
    d = d / max(np.hypot(*d), 1e-9)
    far_a, far_b = np.add(a, 30 * d), np.subtract(b, 30 * d)
    if task["contact"]:
        c.fill_below(far_a, far_b, _SOIL)
    c.segment(a, b, 3, _LINE)
    for k in range(1, len(trace)):
        c.segment(trace[k - 1], trace[k], 2, _TRACE)
    p = np.asarray(pins, dtype=float).reshape(3, 2)
    joints = [(0.0, 0.0), tuple(p[0]), tuple(p[1]), tuple(p[2])]
    for k, (w, color) in enumerate(zip((14, 10, 8), _LINKS)):
        c.segment(joints[k], joints[k + 1], w, color)
    for j in joints[:3]:
        c.dot(j, 5, _PIN)
    return c.img


def write_png(path, img: np.ndarray) -> None:
    """Writes an RGB uint8 array as a PNG file (stdlib zlib; no imaging library needed)."""
    import struct
    import zlib

    img = np.ascontiguousarray(img, dtype=np.uint8)
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)
