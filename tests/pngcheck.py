"""Checks on written figures: a valid PNG of the expected size whose plotted lines are really drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# matplotlib's default colour cycle: the n-th line of an axes is drawn in LINE_COLOURS[n]
LINE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")


def read_png(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """The image as (height, width, 3) uint8, after checking it is a complete PNG of ``size`` (width, height) pixels."""
    from PIL import Image

    path = Path(path)
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    with Image.open(path) as image:
        image.verify()  # checksums of every chunk: a truncated or corrupt file fails here
    with Image.open(path) as image:
        assert image.format == "PNG" and image.size == size, (path, image.size, size)
        return np.asarray(image.convert("RGB"))


def _rgb(colour: str) -> np.ndarray:
    return np.array([int(colour[i: i + 2], 16) for i in (1, 3, 5)], dtype=float)


def colour_pixels(image: np.ndarray, colour: str, tolerance: int = 30) -> int:
    """How many pixels are within ``tolerance`` (per channel) of ``colour`` ('#rrggbb')."""
    return int((np.abs(image.astype(int) - _rgb(colour)).max(axis=-1) <= tolerance).sum())


def blended_pixels(image: np.ndarray, colour: str, min_alpha: float = 0.3, tolerance: float = 12.0) -> np.ndarray:
    """Mask of the pixels that are ``colour`` drawn over white with some opacity >= ``min_alpha``
    (a translucent or anti-aliased line of that colour), not grey text, grid or another colour."""
    rgb, pixels = _rgb(colour), image.astype(float)
    ink_of_colour = 255.0 - rgb
    alpha = ((255.0 - pixels) @ ink_of_colour) / (ink_of_colour @ ink_of_colour)
    residual = np.abs(pixels - (255.0 - alpha[..., None] * ink_of_colour)).max(axis=-1)
    return (alpha >= min_alpha) & (alpha <= 1.05) & (residual <= tolerance)


def ink(image: np.ndarray) -> float:
    """Fraction of pixels that are not the white figure background."""
    return float((image.min(axis=-1) < 230).mean())
