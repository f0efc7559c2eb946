"""Procedural floor textures and the static floor image seen by a fixed camera.

The camera does not move during a sequence, so the floor is rendered once (with exact lens
distortion, through a per-pixel remap) and each frame only copies it and applies the light.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fleetsight.arena.camera import Camera
from fleetsight.arena.settings import FloorStyle

# What floor_style "random" draws from. "stripes" is held out: no training run sees it, so a
# labelled set rendered on it is a new domain (the fine-tuning test and walk-through use it).
FLOOR_STYLES: tuple[FloorStyle, ...] = ("tiles", "concrete", "planks", "checker", "speckle")
HELD_OUT_FLOOR_STYLES: tuple[FloorStyle, ...] = ("stripes",)
_MAX_TEXTURE_PX = 2048
_MIN_METRES_PER_PX = 0.002


@dataclass(frozen=True)
class FloorTexture:
    """A texture (rows along world +y, columns along +x) anchored at world (x0, y0)."""

    image_bgr: np.ndarray  # (h, w, 3) uint8
    origin_xy: tuple[float, float]  # world metres of texel (0, 0)
    metres_per_px: float


@dataclass(frozen=True)
class FloorView:
    """What the camera sees of the floor: colour and depth, both (H, W)."""

    image_bgr: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, optical-axis depth; inf where a ray misses the floor


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> np.ndarray:
    """Smooth noise in [0, 1], (h, w) float32, with about `cells` features across the wider side."""
    h, w = shape
    scale = max(h, w) / max(cells, 1)
    grid = rng.random((max(2, int(h / scale) + 2), max(2, int(w / scale) + 2)), dtype=np.float32)
    return cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC).clip(0.0, 1.0)


def _fractal_noise(
    rng: np.random.Generator, shape: tuple[int, int], base_cells: int, octaves: int = 4
) -> np.ndarray:
    total, weight, norm = np.zeros(shape, np.float32), 1.0, 0.0
    for octave in range(octaves):
        total += weight * _value_noise(rng, shape, base_cells * 2**octave)
        norm, weight = norm + weight, weight * 0.5
    return total / norm


def _random_base_colour(rng: np.random.Generator) -> np.ndarray:
    """A plausible floor colour (BGR, 0..255): greys, beiges, blue-greys, greens, wood."""
    palettes = np.array(
        [
            [150, 150, 150],
            [120, 150, 175],
            [165, 150, 120],
            [95, 110, 95],
            [70, 110, 150],
            [200, 200, 195],
            [85, 85, 90],
            [110, 120, 60],
        ],
        dtype=np.float32,
    )
    colour: np.ndarray = palettes[rng.integers(len(palettes))] * rng.uniform(0.8, 1.15)
    return colour


def _cell_variation(
    rng: np.random.Generator, index_x: np.ndarray, index_y: np.ndarray, spread: float
) -> np.ndarray:
    """Per-cell brightness factor from integer cell indices, (h, w) float32."""
    table = rng.uniform(
        1.0 - spread, 1.0 + spread, size=(index_y.max() + 1, index_x.max() + 1)
    ).astype(np.float32)
    variation: np.ndarray = table[index_y[:, None], index_x[None, :]]
    return variation


def make_floor_texture(
    rng: np.random.Generator, style: FloorStyle, size_px: tuple[int, int], metres_per_px: float
) -> np.ndarray:
    """A (h, w, 3) uint8 BGR texture of the given style; `size_px` is (h, w)."""
    h, w = size_px
    base = _random_base_colour(rng)
    ys, xs = np.arange(h) * metres_per_px, np.arange(w) * metres_per_px
    fine = _value_noise(rng, (h, w), max(h, w) // 3)
    shade = 0.9 + 0.2 * _fractal_noise(rng, (h, w), 3)
    if style == "tiles":
        tile, grout = rng.uniform(0.25, 0.6), rng.uniform(0.003, 0.008)
        ix, iy = (xs // tile).astype(int), (ys // tile).astype(int)
        shade = shade * _cell_variation(rng, ix, iy, 0.06)
        line = ((xs % tile) < grout)[None, :] | ((ys % tile) < grout)[:, None]
        shade = np.where(line, 0.55, shade)
    elif style == "checker":
        square = rng.uniform(0.25, 0.6)
        parity = ((xs // square).astype(int)[None, :] + (ys // square).astype(int)[:, None]) % 2
        shade = shade * np.where(parity == 1, rng.uniform(0.55, 0.8), 1.0)
    elif style == "planks":
        width = rng.uniform(0.08, 0.2)
        index = (ys // width).astype(int)
        grain = _value_noise(rng, (h, max(2, w // 40)), w // 80)
        grain = cv2.resize(grain, (w, h), interpolation=cv2.INTER_LINEAR)
        shade = (
            shade
            * _cell_variation(rng, np.zeros(w, int), index, 0.12)[:, :1]
            * (0.85 + 0.3 * grain)
        )
        shade = np.where(((ys % width) < 0.003)[:, None], 0.5, shade)
    elif style == "stripes":  # broad diagonal carpet stripes in two colours
        period = rng.uniform(0.15, 0.35)
        band = (((xs[None, :] + ys[:, None]) // (period / 2)).astype(int) % 2).astype(np.float32)
        second = _random_base_colour(rng) / np.maximum(base, 1.0)
        texture = shade[..., None] * (
            base * (1 - band[..., None]) + base * second * band[..., None]
        )
        texture = texture * (0.94 + 0.12 * fine)[..., None]
        return np.asarray(cv2.GaussianBlur(np.clip(texture, 0, 255).astype(np.uint8), (3, 3), 0))
    elif style == "speckle":
        specks = rng.random((h, w), dtype=np.float32) > 0.985
        shade = np.where(specks, rng.uniform(0.4, 1.5), shade)
    else:  # concrete
        shade = 0.75 + 0.5 * _fractal_noise(rng, (h, w), 6, octaves=5)
    shade = shade * (0.94 + 0.12 * fine)
    texture = np.clip(shade[..., None] * base[None, None, :], 0, 255).astype(np.uint8)
    return np.asarray(cv2.GaussianBlur(texture, (3, 3), 0))


def _floor_hits(camera: Camera, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) where each pixel ray meets z = 0, (H, W, 2), and the depth there, (H, W)."""
    rotation = camera.T_world_camera[:3, :3].astype(np.float32)
    centre = camera.centre_world.astype(np.float32)
    directions = (
        np.concatenate([rays, np.ones(rays.shape[:2] + (1,), np.float32)], axis=2) @ rotation.T
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = -centre[2] / directions[..., 2]
    depth = np.where(depth > 0, depth, np.inf).astype(np.float32)
    finite = np.where(np.isfinite(depth), depth, 0.0)[..., None]
    return centre[None, None, :2] + finite * directions[..., :2], depth


def build_floor_texture(
    camera: Camera, rays: np.ndarray, rng: np.random.Generator, style: FloorStyle
) -> FloorTexture:
    """A texture big enough for the visible floor (clipped to 30 m), at <= 2048 px a side."""
    hits, depth = _floor_hits(camera, rays[::8, ::8])
    seen = hits[np.isfinite(depth)]
    centre = camera.centre_world[:2]
    low = np.maximum(seen.min(axis=0) - 0.5, centre - 15.0) if len(seen) else centre - 2.0
    high = np.minimum(seen.max(axis=0) + 0.5, centre + 15.0) if len(seen) else centre + 2.0
    metres_per_px = max(_MIN_METRES_PER_PX, float(np.max(high - low)) / _MAX_TEXTURE_PX)
    size = np.ceil((high - low) / metres_per_px).astype(int) + 1
    image = make_floor_texture(rng, style, (int(size[1]), int(size[0])), metres_per_px)
    return FloorTexture(image, (float(low[0]), float(low[1])), metres_per_px)


def render_floor(
    camera: Camera,
    rays: np.ndarray,
    texture: FloorTexture,
    wall_bgr: tuple[int, int, int] = (90, 90, 95),
) -> FloorView:
    """The floor as the camera sees it, with distortion, sampled once per sequence."""
    hits, depth = _floor_hits(camera, rays)
    map_x = ((hits[..., 0] - texture.origin_xy[0]) / texture.metres_per_px).astype(np.float32)
    map_y = ((hits[..., 1] - texture.origin_xy[1]) / texture.metres_per_px).astype(np.float32)
    image = cv2.remap(
        texture.image_bgr, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )
    image[~np.isfinite(depth)] = wall_bgr
    return FloorView(image, depth)
