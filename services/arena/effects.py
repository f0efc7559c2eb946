"""Sensor effects: lighting drift, noise, per-robot motion blur, JPEG, RealSense-like depth.

Random tables (noise frames, hole masks) are drawn once per sequence, so a frame costs a few
saturating adds instead of fresh random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fleetsight.arena.settings import EffectsConfig, LightingConfig, Range

_NOISE_BANK_SIZE = 4


def _draw(rng: np.random.Generator, value: Range) -> float:
    return float(rng.uniform(value[0], value[1])) if value[1] > value[0] else float(value[0])


@dataclass(frozen=True)
class Lighting:
    """One sequence's light: direction towards the light (world, unit), ambient/diffuse, gain
    drift."""

    direction: np.ndarray  # (3,)
    ambient: float
    diffuse: float
    gain: float
    flicker_amplitude: float
    flicker_period_s: float
    flicker_phase: float

    @classmethod
    def sample(cls, config: LightingConfig, rng: np.random.Generator) -> Lighting:
        elevation, azimuth = np.deg2rad(_draw(rng, config.elevation_deg)), rng.uniform(0, 2 * np.pi)
        direction = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        return cls(
            direction,
            _draw(rng, config.ambient),
            _draw(rng, config.diffuse),
            _draw(rng, config.gain),
            _draw(rng, config.flicker_amplitude),
            _draw(rng, config.flicker_period_s),
            float(rng.uniform(0, 2 * np.pi)),
        )

    def gain_at(self, time_s: float) -> float:
        """Overall brightness factor at time_s (slow drift, like daylight or dimming lights)."""
        return float(
            self.gain
            * (
                1.0
                + self.flicker_amplitude
                * np.sin(2 * np.pi * time_s / self.flicker_period_s + self.flicker_phase)
            )
        )

    def shade(self, normals_world: np.ndarray) -> np.ndarray:
        """Lambert factor per face, (F,), from world normals (F, 3)."""
        lit: np.ndarray = np.clip(normals_world @ self.direction, 0.0, None)
        return self.ambient + self.diffuse * lit

    def shadow_offset(self, height_m: float) -> np.ndarray:
        """Floor shift (2,) metres of the shadow of something `height_m` tall."""
        return -self.direction[:2] / max(float(self.direction[2]), 0.2) * height_m


class SensorNoise:
    """Additive Gaussian pixel noise from a small bank of precomputed frames."""

    def __init__(self, shape: tuple[int, int], sigma: float, rng: np.random.Generator):
        # Split into positive and negative uint8 parts: two saturating uint8 ops beat one
        # mixed-type add.
        self.frames: list[tuple[np.ndarray, np.ndarray]] = []
        for _ in range(_NOISE_BANK_SIZE if sigma > 0 else 0):
            noise = np.round(rng.normal(0.0, sigma, size=shape + (3,))).clip(-255, 255)
            self.frames.append(
                (noise.clip(0, None).astype(np.uint8), (-noise).clip(0, None).astype(np.uint8))
            )

    def apply(self, image: np.ndarray, frame_rng: np.random.Generator) -> np.ndarray:
        if not self.frames:
            return image
        brighter, darker = self.frames[int(frame_rng.integers(len(self.frames)))]
        cv2.add(image, brighter, dst=image)
        return cv2.subtract(image, darker, dst=image)


def line_kernel(displacement_px: np.ndarray) -> np.ndarray | None:
    """Normalised box kernel along a 2D displacement, or None when the blur is under a pixel."""
    length = float(np.linalg.norm(displacement_px))
    if not np.isfinite(length) or length < 1.0:
        return None
    size = int(np.ceil(length)) | 1
    kernel = np.zeros((size, size), np.float32)
    half = (size - 1) / 2.0
    direction = displacement_px / length * (length / 2.0)
    start = (int(round(half - direction[0])), int(round(half - direction[1])))
    end = (int(round(half + direction[0])), int(round(half + direction[1])))
    cv2.line(kernel, start, end, 1.0, 1, cv2.LINE_AA)
    normalised: np.ndarray = kernel / kernel.sum()
    return normalised


def blur_region(
    image: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int], kernel: np.ndarray
) -> None:
    """Motion-blur the robot drawn in `mask` (uint8, full frame) inside `box` (x0, y0, x1, y1),
    in place."""
    x0, y0, x1, y1 = box
    region, region_mask = image[y0:y1, x0:x1], mask[y0:y1, x0:x1]
    blurred = cv2.filter2D(region, -1, kernel, borderType=cv2.BORDER_REPLICATE)
    # Where the robot smears: its own pixels plus the kernel's reach around them.
    reach = cv2.filter2D(
        region_mask, -1, (kernel > 0).astype(np.float32), borderType=cv2.BORDER_CONSTANT
    )
    cv2.copyTo(blurred, reach, region)  # writes into the view `region`, i.e. into `image`


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    if decoded is None:
        raise RuntimeError("JPEG decoding failed")
    return decoded


class DepthSensor:
    """RealSense-like aligned depth: noise growing with z squared, 1 mm steps, holes as 0."""

    def __init__(self, shape: tuple[int, int], noise: bool, holes: bool, rng: np.random.Generator):
        self.noise = (
            [rng.standard_normal(shape).astype(np.float32) for _ in range(_NOISE_BANK_SIZE)]
            if noise
            else []
        )
        self.holes = [self._hole_mask(shape, rng) for _ in range(_NOISE_BANK_SIZE)] if holes else []

    @staticmethod
    def _hole_mask(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        coarse = rng.random((max(2, shape[0] // 24), max(2, shape[1] // 24)), dtype=np.float32)
        smooth = cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
        return smooth > 0.93

    def apply(self, depth_m: np.ndarray, frame_rng: np.random.Generator) -> np.ndarray:
        depth = depth_m.copy()
        if self.noise:
            sigma = 0.001 + 0.0015 * depth * depth
            depth += sigma * self.noise[int(frame_rng.integers(len(self.noise)))]
        if self.holes:
            edges = (
                np.abs(cv2.Laplacian(depth_m, cv2.CV_32F)) > 0.05
            )  # flying pixels at depth steps
            depth[edges | self.holes[int(frame_rng.integers(len(self.holes)))]] = 0.0
        depth = np.round(depth * 1000.0) / 1000.0
        depth[~np.isfinite(depth)] = 0.0
        return depth.astype(np.float32)


def sample_effects(config: EffectsConfig, rng: np.random.Generator) -> dict[str, float]:
    """This sequence's noise sigma, exposure (s) and shadow strength."""
    return {
        "noise_sigma": _draw(rng, config.noise_sigma),
        "exposure_s": _draw(rng, config.exposure_ms) / 1000.0,
        "shadow_strength": _draw(rng, config.shadow_strength),
    }
