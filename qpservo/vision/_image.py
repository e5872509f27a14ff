"""Checks shared by the image measurements."""

from __future__ import annotations

import numpy as np

from ..errors import InvalidShapeError


def as_rgb(image) -> np.ndarray:
    """Return ``image`` as a contiguous uint8 RGB array (H, W, 3); raise InvalidShapeError otherwise."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InvalidShapeError(f"image must be an RGB array of shape (H, W, 3), got {img.shape}")
    if img.dtype != np.uint8:
        raise InvalidShapeError(f"image must have dtype uint8, got {img.dtype}")
    return np.ascontiguousarray(img)
