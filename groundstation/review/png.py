"""A plot as PNG with numpy and zlib only (matplotlib is not a dependency).

``plot_png`` draws line series into an RGB array (each segment sampled densely
enough to leave no gaps), with a frame, grid lines, the y range and x range as
numbers and a legend in a 3x5 pixel font, scaled up 2x, then ``png_bytes``
writes the array as an 8-bit RGB PNG (signature, IHDR, one zlib IDAT, a tEXt
title, IEND; CRC-32 per chunk as the PNG spec requires). Honest limits: no
anti-aliasing, no axis tick labels beyond the ranges, capital letters only.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["PlotSeries", "plot_png", "png_bytes"]

_GLYPHS = {
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111",
    "3": "111001111001111", "4": "101101111001001", "5": "111100111001111",
    "6": "111100111101111", "7": "111001001010010", "8": "111101111101111",
    "9": "111101111001111", "-": "000000111000000", "+": "000010111010000",
    ".": "000000000000010", ",": "000000000010100", ":": "000010000010000",
    "(": "010100100100010", ")": "010001001001010", "/": "001001010100100",
    "'": "010010000000000", "=": "000111000111000", "_": "000000000000111",
    " ": "000000000000000", "A": "010101111101101", "B": "110101110101110",
    "C": "011100100100011", "D": "110101101101110", "E": "111100110100111",
    "F": "111100110100100", "G": "011100101101011", "H": "101101111101101",
    "I": "111010010010111", "J": "001001001101010", "K": "101101110101101",
    "L": "100100100100111", "M": "101111111101101", "N": "110101101101101",
    "O": "010101101101010", "P": "110101110100100", "Q": "010101101110011",
    "R": "110101110101101", "S": "011100010001110", "T": "111010010010010",
    "U": "101101101101111", "V": "101101101101010", "W": "101101111111101",
    "X": "101101010101101", "Y": "101101010010010", "Z": "111001010100111",
}  # fmt: skip
_SCALE = 2
_BG = (255, 255, 255)
_FG = (40, 40, 40)
_GRID = (225, 225, 225)

UInt8Array = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class PlotSeries:
    """One line: label, values (NaN leaves a gap) and an ``#rrggbb`` colour."""

    label: str
    y: npt.ArrayLike
    color: str = "#0072b2"


def _rgb(color: str) -> tuple[int, int, int]:
    c = color.lstrip("#")
    if len(c) != 6:
        return _FG
    return (int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16))


def png_bytes(image: UInt8Array, *, title: str = "") -> bytes:
    """Encode an ``(h, w, 3)`` uint8 RGB array as PNG.

    Parameters
    ----------
    image : ndarray, shape (h, w, 3), uint8
        The pixels, row 0 at the top.
    title : str
        Stored as a ``tEXt`` ``Title`` chunk (Latin-1).

    Returns
    -------
    bytes
        A complete PNG file.

    """
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        msg = f"expected an (h, w, 3) uint8 image, got {image.shape} {image.dtype}"
        raise ValueError(msg)
    h, w, _ = image.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    # Each scanline starts with filter type 0 (none).
    raw = np.concatenate([np.zeros((h, 1), dtype=np.uint8), image.reshape(h, w * 3)], axis=1)
    out = b"\x89PNG\r\n\x1a\n"
    out += chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    if title:
        out += chunk(b"tEXt", b"Title\x00" + title.encode("latin-1", "replace"))
    out += chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
    out += chunk(b"IEND", b"")
    return out


def _text(img: UInt8Array, x: int, y: int, text: str, color: tuple[int, int, int]) -> int:
    """Draw ``text`` with its top-left at (x, y); returns the x after it."""
    h, w, _ = img.shape
    for ch in text.upper():
        bits = _GLYPHS.get(ch, _GLYPHS[" "])
        for i, bit in enumerate(bits):
            if bit == "1":
                r, c = divmod(i, 3)
                y0, x0 = y + r * _SCALE, x + c * _SCALE
                if 0 <= y0 < h - _SCALE and 0 <= x0 < w - _SCALE:
                    img[y0 : y0 + _SCALE, x0 : x0 + _SCALE] = color
        x += 4 * _SCALE
    return x


def _fmt(v: float) -> str:
    if v == 0 or 0.01 <= abs(v) < 100_000:
        return f"{v:.4g}"
    return f"{v:.2e}"


def plot_png(
    x: npt.ArrayLike,
    series: Sequence[PlotSeries],
    *,
    title: str = "",
    x_label: str = "T (S)",
    width: int = 800,
    height: int = 360,
) -> bytes:
    """Draw line series sharing ``x`` and return the PNG.

    Parameters
    ----------
    x : array_like, shape (n,)
        Shared x values (NaN-free, increasing).
    series : sequence of PlotSeries
        Each with n values.
    title : str
        Drawn at the top and stored in a ``tEXt`` chunk.
    x_label : str
        Drawn under the x range.
    width, height : int
        Image size in pixels (at least 200 x 120).

    Returns
    -------
    bytes
        The PNG file.

    """
    width = max(int(width), 200)
    height = max(int(height), 120)
    xa = np.asarray(x, dtype=np.float64)
    ys = [np.asarray(s.y, dtype=np.float64) for s in series]
    for y in ys:
        if y.shape != xa.shape:
            msg = f"every series must have the shape of x {xa.shape}, got {y.shape}"
            raise ValueError(msg)
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = _BG
    left, right, top, bottom = 70, width - 10, 22, height - 40
    finite = [y[np.isfinite(y)] for y in ys]
    values = np.concatenate(finite) if finite else np.zeros(0)
    y_lo, y_hi = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    if y_hi - y_lo < 1e-12:
        y_lo, y_hi = y_lo - 1.0, y_hi + 1.0
    pad = 0.05 * (y_hi - y_lo)
    y_lo, y_hi = y_lo - pad, y_hi + pad
    x_lo, x_hi = (float(xa[0]), float(xa[-1])) if xa.size else (0.0, 1.0)
    if x_hi - x_lo < 1e-12:
        x_hi = x_lo + 1.0
    # Grid: quarters of both axes.
    for k in range(5):
        gy = round(top + k * (bottom - top) / 4)
        gx = round(left + k * (right - left) / 4)
        img[gy, left:right] = _GRID
        img[top:bottom, gx] = _GRID
    if y_lo < 0 < y_hi:
        zy = round(bottom - (0 - y_lo) / (y_hi - y_lo) * (bottom - top))
        img[zy, left:right] = (180, 180, 180)
    for y, s in zip(ys, series, strict=True):
        _draw_line(
            img, xa, y, (x_lo, x_hi, y_lo, y_hi), (left, right, top, bottom), color=_rgb(s.color)
        )
    img[top, left:right] = _FG
    img[bottom, left:right] = _FG
    img[top:bottom, left] = _FG
    img[top:bottom, right - 1] = _FG
    _text(img, 4, top, _fmt(y_hi), _FG)
    _text(img, 4, bottom - 10, _fmt(y_lo), _FG)
    _text(img, left, bottom + 6, _fmt(x_lo), _FG)
    label = _fmt(x_hi)
    _text(img, right - 8 * len(label), bottom + 6, label, _FG)
    _text(img, (left + right) // 2 - 4 * len(x_label), bottom + 6, x_label, _FG)
    _text(img, left, 4, title, _FG)
    lx = left
    for s in series:
        color = _rgb(s.color)
        img[bottom + 26 : bottom + 30, lx : lx + 14] = color
        lx = _text(img, lx + 18, bottom + 22, s.label, color) + 12
    return png_bytes(img, title=title)


def _draw_line(
    img: UInt8Array,
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    ranges: tuple[float, float, float, float],
    box: tuple[int, int, int, int],
    *,
    color: tuple[int, int, int],
) -> None:
    x_lo, x_hi, y_lo, y_hi = ranges
    left, right, top, bottom = box
    px = left + (x - x_lo) / (x_hi - x_lo) * (right - 1 - left)
    py = bottom - (y - y_lo) / (y_hi - y_lo) * (bottom - top)
    ok = np.isfinite(px) & np.isfinite(py)
    seg = ok[:-1] & ok[1:]
    if not seg.any():
        if ok.any():
            img[py[ok].astype(int).clip(top, bottom), px[ok].astype(int).clip(left, right - 1)] = (
                color
            )
        return
    x0, x1 = px[:-1][seg], px[1:][seg]
    y0, y1 = py[:-1][seg], py[1:][seg]
    # Enough samples per segment that consecutive pixels touch.
    steps = np.maximum(np.ceil(np.maximum(np.abs(x1 - x0), np.abs(y1 - y0))), 1).astype(int)
    total = int(steps.sum())
    if total > 4_000_000:  # far more points than pixels: the caller should decimate
        steps = np.minimum(steps, max(1, 4_000_000 // max(1, steps.size)))
        total = int(steps.sum())
    owner = np.repeat(np.arange(steps.size), steps)
    frac = (np.arange(total) - np.repeat(np.cumsum(steps) - steps, steps)) / steps[owner]
    xs = np.rint(x0[owner] + (x1 - x0)[owner] * frac).astype(int)
    ys = np.rint(y0[owner] + (y1 - y0)[owner] * frac).astype(int)
    xs = xs.clip(left, right - 1)
    ys = ys.clip(top, bottom)
    img[ys, xs] = color
