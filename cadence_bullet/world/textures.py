"""Procedural textures: brick, siding, stucco, shingles, asphalt, concrete, grass, bark, leaves,
car paint and glass.

Each material has a drawing function and a physical repeat size (metres per texture tile) so that
texture density falls off with distance the way real surfaces do: the texture gradient is one of
the monocular depth cues the depth network learns from. Textures are seeded by the world seed and
the material name, so the same world gives byte-identical images.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

Image = np.ndarray  # (S, S, 3) uint8 RGB


@dataclass(frozen=True)
class Material:
    """A texture drawer and the size in metres that one texture repeat covers."""

    draw: Callable[[int, np.random.Generator], Image]
    repeat_u_m: float
    repeat_v_m: float


def _noise(size: int, rng: np.random.Generator, scale: int, octaves: int = 3) -> np.ndarray:
    """Smooth value noise in [0, 1], (size, size) float32."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = max(2, size // max(1, scale >> o))
        grid = rng.random((cells, cells)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out /= total
    return np.clip((out - out.min()) / max(1e-6, float(np.ptp(out))), 0, 1)


def _tint(base: tuple[int, int, int], shade: np.ndarray) -> Image:
    """Multiply an RGB colour by a (S, S) shade field around 1."""
    img = np.asarray(base, np.float32)[None, None, :] * shade[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def _grain(size: int, rng: np.random.Generator, amount: float) -> np.ndarray:
    return 1.0 + amount * (rng.random((size, size)).astype(np.float32) - 0.5)


def brick(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        # one repeat is a storey-high, 4 m wide facade: brick courses plus one window
        img = _tint((190, 185, 175), _grain(s, rng, 0.15))  # mortar
        rows = 32
        bh = s / rows
        for r in range(rows):
            off = (r % 2) * 0.5
            y0, y1 = int(r * bh + 1), int((r + 1) * bh - 1)
            n = 12
            for k in range(-1, n + 1):
                x0 = int((k + off) * s / n + 1)
                x1 = int((k + 1 + off) * s / n - 1)
                f = rng.uniform(0.75, 1.15)
                c = tuple(int(min(255, ch * f)) for ch in color)
                cv2.rectangle(img, (max(0, x0), y0), (min(s - 1, x1), y1), c, -1)
        img = (img * _grain(s, rng, 0.2)[..., None]).clip(0, 255).astype(np.uint8)
        return _window(img, s)
    return draw


def siding(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        shade = np.ones((s, s), np.float32)
        boards = 16
        y = np.arange(s)[:, None] % (s / boards) / (s / boards)
        shade = shade * (0.78 + 0.22 * y)  # each board darker at its lower lap
        shade = shade * _grain(s, rng, 0.08) * (0.92 + 0.16 * _noise(s, rng, 64))
        return _window(_tint(color, shade), s)
    return draw


def stucco(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        shade = (0.85 + 0.25 * _noise(s, rng, 16, 4)) * _grain(s, rng, 0.12)
        return _window(_tint(color, shade), s)
    return draw


def _window(img: Image, s: int) -> Image:
    """A framed window in the middle of a facade repeat (the image's top is the storey's top)."""
    x0, x1 = int(0.32 * s), int(0.68 * s)
    y0, y1 = int(0.22 * s), int(0.62 * s)
    cv2.rectangle(img, (x0 - 3, y0 - 3), (x1 + 3, y1 + 3), (235, 235, 230), -1)
    glass = np.linspace(60, 110, y1 - y0, dtype=np.float32)[:, None, None] * [0.8, 0.9, 1.0]
    img[y0:y1, x0:x1] = glass.astype(np.uint8)
    cv2.line(img, ((x0 + x1) // 2, y0), ((x0 + x1) // 2, y1), (235, 235, 230), max(1, s // 96))
    cv2.line(img, (x0, (y0 + y1) // 2), (x1, (y0 + y1) // 2), (235, 235, 230), max(1, s // 96))
    cv2.rectangle(img, (x0 - 5, y1 + 2), (x1 + 5, y1 + 6), (210, 210, 205), -1)  # sill
    return img


def shingles(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        img = np.zeros((s, s, 3), np.uint8)
        rows = 12
        rh = s / rows
        for r in range(rows):
            off = (r % 2) * 0.5
            n = 10
            for k in range(-1, n + 1):
                f = rng.uniform(0.7, 1.15)
                c = tuple(int(min(255, ch * f)) for ch in color)
                x0, x1 = int((k + off) * s / n), int((k + 1 + off) * s / n) - 1
                cv2.rectangle(img, (max(0, x0), int(r * rh)), (min(s - 1, x1), int((r + 1) * rh) - 2), c, -1)
            cv2.line(img, (0, int((r + 1) * rh) - 1), (s, int((r + 1) * rh) - 1),
                     tuple(int(ch * 0.45) for ch in color), 1)
        return (img * _grain(s, rng, 0.25)[..., None]).clip(0, 255).astype(np.uint8)
    return draw


def speckled(color: tuple[int, int, int], blotch: float, grain: float, scale: int = 32):
    """Asphalt, concrete, gravel, grass: noise blotches plus per-pixel grain."""
    def draw(s: int, rng: np.random.Generator) -> Image:
        shade = (1 - blotch / 2 + blotch * _noise(s, rng, scale)) * _grain(s, rng, grain)
        return _tint(color, shade)
    return draw


def slabs(color: tuple[int, int, int]):
    """Concrete sidewalk and driveway slabs with joints."""
    def draw(s: int, rng: np.random.Generator) -> Image:
        img = speckled(color, 0.15, 0.18)(s, rng)
        for k in range(0, s, s // 2):
            cv2.line(img, (k, 0), (k, s), (115, 115, 110), max(1, s // 128))
            cv2.line(img, (0, k), (s, k), (115, 115, 110), max(1, s // 128))
        return img
    return draw


def bark(s: int, rng: np.random.Generator) -> Image:
    stripes = cv2.resize(rng.random((4, s // 4)).astype(np.float32), (s, s), interpolation=cv2.INTER_LINEAR)
    return _tint((95, 70, 50), (0.6 + 0.6 * stripes) * _grain(s, rng, 0.3))


def leaves(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        shade = 0.55 + 0.9 * _noise(s, rng, 8, 4)
        dots = (rng.random((s, s)) < 0.08).astype(np.float32)
        return _tint(color, shade * (1 - 0.35 * dots) * _grain(s, rng, 0.25))
    return draw


def paint(color: tuple[int, int, int]):
    def draw(s: int, rng: np.random.Generator) -> Image:
        y = np.linspace(1.15, 0.75, s, dtype=np.float32)[:, None] * np.ones((1, s), np.float32)
        img = _tint(color, y * _grain(s, rng, 0.04))
        cv2.line(img, (0, s // 3), (s, s // 3), tuple(int(c * 0.6) for c in color), max(1, s // 64))
        return img
    return draw


def glass(s: int, rng: np.random.Generator) -> Image:
    y = np.linspace(0.5, 1.1, s, dtype=np.float32)[:, None] * np.ones((1, s), np.float32)
    img = _tint((70, 85, 100), y * _grain(s, rng, 0.05))
    cv2.rectangle(img, (0, 0), (s - 1, s - 1), (40, 40, 40), max(2, s // 24))
    return img


def marking(s: int, rng: np.random.Generator) -> Image:
    return _tint((235, 235, 225), _grain(s, rng, 0.1))


def wood_fence(s: int, rng: np.random.Generator) -> Image:
    img = speckled((150, 110, 70), 0.2, 0.2, 16)(s, rng)
    for k in range(0, s, s // 8):
        cv2.line(img, (k, 0), (k, s), (80, 55, 35), max(1, s // 100))
    return img


MATERIALS: dict[str, Material] = {
    "brick_red": Material(brick((150, 60, 45)), 4.0, 2.9),
    "brick_brown": Material(brick((120, 80, 55)), 4.0, 2.9),
    "siding_white": Material(siding((225, 225, 218)), 4.0, 2.9),
    "siding_blue": Material(siding((120, 150, 180)), 4.0, 2.9),
    "siding_yellow": Material(siding((220, 200, 130)), 4.0, 2.9),
    "siding_grey": Material(siding((150, 155, 160)), 4.0, 2.9),
    "stucco_beige": Material(stucco((215, 195, 160)), 4.0, 2.9),
    "shingle_dark": Material(shingles((70, 70, 75)), 3.0, 3.0),
    "shingle_red": Material(shingles((140, 60, 45)), 3.0, 3.0),
    "shingle_brown": Material(shingles((110, 80, 55)), 3.0, 3.0),
    "shingle_grey": Material(shingles((120, 120, 115)), 3.0, 3.0),
    "roof_flat": Material(speckled((90, 90, 90), 0.3, 0.3), 3.0, 3.0),
    "asphalt": Material(speckled((70, 70, 72), 0.35, 0.45, 16), 4.0, 4.0),
    "concrete": Material(slabs((175, 172, 165)), 3.0, 3.0),
    "gravel": Material(speckled((165, 150, 120), 0.3, 0.6, 8), 2.0, 2.0),
    "grass": Material(speckled((80, 130, 55), 0.5, 0.5, 24), 4.0, 4.0),
    "grass_park": Material(speckled((70, 140, 60), 0.5, 0.5, 24), 4.0, 4.0),
    "grass_field": Material(speckled((130, 140, 70), 0.6, 0.5, 32), 6.0, 6.0),
    "bark": Material(bark, 1.0, 2.0),
    "leaves_green": Material(leaves((55, 110, 40)), 2.0, 2.0),
    "leaves_light": Material(leaves((100, 150, 55)), 2.0, 2.0),
    "leaves_autumn": Material(leaves((170, 110, 40)), 2.0, 2.0),
    "leaves_dark": Material(leaves((30, 75, 40)), 2.0, 2.0),
    "hedge": Material(leaves((45, 95, 40)), 1.5, 1.5),
    "wood_fence": Material(wood_fence, 2.0, 2.0),
    "metal": Material(speckled((120, 122, 125), 0.1, 0.1), 1.0, 1.0),
    "paint_marking": Material(marking, 1.0, 1.0),
    "paint_red": Material(paint((170, 30, 30)), 4.5, 1.0),
    "paint_blue": Material(paint((30, 60, 150)), 4.5, 1.0),
    "paint_silver": Material(paint((180, 182, 185)), 4.5, 1.0),
    "paint_black": Material(paint((35, 35, 38)), 4.5, 1.0),
    "paint_white": Material(paint((230, 230, 230)), 4.5, 1.0),
    "paint_green": Material(paint((40, 110, 60)), 4.5, 1.0),
    "car_glass": Material(glass, 2.5, 0.8),
    "rubber": Material(speckled((25, 25, 25), 0.1, 0.1), 1.0, 1.0),
    "underlay": Material(speckled((85, 95, 70), 0.3, 0.3), 4.0, 4.0),
}


GROUND_MATERIALS = frozenset({"grass", "grass_park", "grass_field", "asphalt", "concrete", "gravel", "paint_marking",
                              "underlay"})
"""Materials of flat ground surfaces (drawn after everything that stands on them)."""


def draw_texture(name: str, size_px: int, seed: int) -> Image:
    """The (size_px, size_px, 3) uint8 RGB texture of material ``name`` for world ``seed``."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return MATERIALS[name].draw(size_px, rng)
