"""Fisheye lens models: pixel <-> ray direction, as pure functions of a frozen config.

Conventions (shared with every image stream of the project):

- Directions are in the MuJoCo camera frame: +x right, +y up, the camera looks
  along -z. Returned directions are unit vectors.
- Pixel coordinates (u, v) are continuous, in pixels: (0, 0) is the top-left
  corner of the top-left pixel, u grows to the right, v grows downwards, so the
  centre of pixel (i, j) (row i, column j) is (j + 0.5, i + 0.5).
- theta is the angle between a ray and the optical axis (-z), in radians; r is
  the distance in pixels from the principal point (cx, cy).

Models: "equidistant" r = f * theta; "equisolid" r = 2 f sin(theta / 2). In both,
f (px/rad) is chosen so that the edge of the field of view (theta = fov/2) lands
on the image circle inscribed in the square image (r = size / 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

MODELS = ("equidistant", "equisolid")


@dataclass(frozen=True)
class FisheyeLens:
    """A square fisheye image of `size` px with a `fov_deg` (degrees) circular field of view."""

    size: int = 160
    fov_deg: float = 185.0
    model: str = "equidistant"
    f: float = field(init=False)  # focal length, px/rad
    cx: float = field(init=False)  # principal point, px (continuous coordinates)
    cy: float = field(init=False)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown fisheye model {self.model!r}; choose from {MODELS}")
        if int(self.size) != self.size or self.size < 2:
            raise ValueError(f"size must be an integer >= 2 px, got {self.size!r}")
        # Beyond 360 deg neither mapping is one-to-one (equisolid tops out at 180 deg off-axis).
        if not 0.0 < self.fov_deg < 360.0:
            raise ValueError(f"fov_deg must be in (0, 360), got {self.fov_deg}")
        theta_max = math.radians(self.fov_deg) / 2.0
        radius = self.size / 2.0
        if self.model == "equidistant":
            f = radius / theta_max
        else:
            f = radius / (2.0 * math.sin(theta_max / 2.0))
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "cx", radius)
        object.__setattr__(self, "cy", radius)

    @property
    def theta_max_rad(self) -> float:
        """Half the field of view, radians: the angle seen on the image circle."""
        return math.radians(self.fov_deg) / 2.0

    @property
    def radius_px(self) -> float:
        """Radius of the image circle, px."""
        return self.size / 2.0

    def theta_to_radius(self, theta: np.ndarray) -> np.ndarray:
        """Off-axis angle (rad) -> distance from the principal point (px)."""
        angle: npt.NDArray[np.float64] = np.asarray(theta, dtype=np.float64)
        if self.model == "equidistant":
            return self.f * angle
        return 2.0 * self.f * np.sin(angle / 2.0)

    def radius_to_theta(self, r: np.ndarray) -> np.ndarray:
        """Distance from the principal point (px) -> off-axis angle (rad)."""
        radius: npt.NDArray[np.float64] = np.asarray(r, dtype=np.float64)
        if self.model == "equidistant":
            return radius / self.f
        # Clip so radii past the equisolid horizon (theta = 180 deg) stay finite.
        return 2.0 * np.arcsin(np.clip(radius / (2.0 * self.f), -1.0, 1.0))

    def project(self, dirs: np.ndarray) -> np.ndarray:
        """Camera-frame directions (N, 3), any length > 0 -> pixel coordinates (N, 2) [u, v].

        Directions outside the field of view still get the coordinates the model
        gives them (outside the image circle); the on-axis direction maps to (cx, cy).
        """
        d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        lateral = np.hypot(x, y)
        theta = np.arctan2(lateral, -z)
        r = self.theta_to_radius(theta)
        # Image v grows downwards while camera +y is up, hence the minus sign.
        safe = np.where(lateral > 0.0, lateral, 1.0)
        u = self.cx + r * np.where(lateral > 0.0, x / safe, 0.0)
        v = self.cy - r * np.where(lateral > 0.0, y / safe, 0.0)
        return np.stack([u, v], axis=1)

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) [u, v] -> unit camera-frame directions (N, 3)."""
        p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        dx = p[:, 0] - self.cx
        dy = p[:, 1] - self.cy
        r = np.hypot(dx, dy)
        theta = self.radius_to_theta(r)
        phi = np.arctan2(dy, dx)
        s = np.sin(theta)
        return np.stack([s * np.cos(phi), -s * np.sin(phi), -np.cos(theta)], axis=1)

    def pixel_centres(self) -> np.ndarray:
        """Continuous coordinates of every pixel centre, (size, size, 2) [u, v]."""
        c = np.arange(self.size, dtype=np.float64) + 0.5
        u, v = np.meshgrid(c, c)
        return np.stack([u, v], axis=-1)

    def inside_mask(self) -> np.ndarray:
        """(size, size) bool: pixels whose centre lies inside the image circle."""
        uv = self.pixel_centres()
        r: npt.NDArray[np.float64] = np.hypot(uv[..., 0] - self.cx, uv[..., 1] - self.cy)
        return r <= self.radius_px

    def intrinsics(self) -> dict[str, Any]:
        """The numbers to publish beside every image stream (JSON-ready)."""
        return {
            "model": self.model,
            "f": float(self.f),
            "cx": float(self.cx),
            "cy": float(self.cy),
            "fov_deg": float(self.fov_deg),
            "size": int(self.size),
        }
