"""Terrain surfaces: height ``H(x, y)`` and unit normal ``n(x, y)``, world frame, z up, metres.

Every terrain gives the surface as a graph ``z = H(x, y)``; the normal is the normalised gradient
of the same function, ``n = (−∂H/∂x, −∂H/∂y, 1) / ‖·‖``, so height and normal are always
consistent (the sinkage test and the finite-difference test of A_w rely on it).

- :class:`Flat`: ``H = z0``.
- :class:`Slope`: a plane through the origin at height ``z0``, rising at ``angle`` rad along the
  heading ``heading`` rad (measured from +x towards +y).
- :class:`Rough`: a seeded sum of sinusoids (analytic; exact normals).
- :class:`HeightMap`: a grid (``.npy`` with spacing and origin, or a greyscale PNG with a height
  scale) interpolated by a bicubic spline (scipy ``RectBivariateSpline``), whose analytic gradient
  gives the normals.  Outside the grid the edge value is held.

A terrain that changes as wheels pass (ruts) only needs to implement the same two methods; the
contact module asks for height and normal every step and never caches them.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np


class TerrainError(ValueError):
    """Bad terrain input; one line naming the file and the field."""


def _normal_from_gradient(Hx: np.ndarray, Hy: np.ndarray) -> np.ndarray:
    n = np.stack([-Hx, -Hy, np.ones_like(Hx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


class Terrain:
    kind = "terrain"

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def normal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        Hx, Hy = self.gradient(np.asarray(x, float), np.asarray(y, float))
        return _normal_from_gradient(Hx, Hy)

    def grid(self, x_range: tuple[float, float], y_range: tuple[float, float], n: int = 64):
        """Sample the surface on a regular grid (for plotting and playback)."""
        xs = np.linspace(*x_range, n)
        ys = np.linspace(*y_range, n)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        return X, Y, self.height(X, Y)


@dataclass(frozen=True)
class Flat(Terrain):
    z0: float = 0.0  # m
    kind = "flat"

    def height(self, x, y):
        return np.full(np.shape(x), self.z0, dtype=float)

    def gradient(self, x, y):
        z = np.zeros(np.shape(x))
        return z, z.copy()


@dataclass(frozen=True)
class Slope(Terrain):
    angle: float = 0.0     # rad, inclination
    heading: float = 0.0   # rad, direction of steepest ascent, from +x towards +y
    z0: float = 0.0        # m, height at the origin
    kind = "slope"

    def _g(self):
        g = np.tan(self.angle)
        return g * np.cos(self.heading), g * np.sin(self.heading)

    def height(self, x, y):
        gx, gy = self._g()
        return self.z0 + gx * np.asarray(x, float) + gy * np.asarray(y, float)

    def gradient(self, x, y):
        gx, gy = self._g()
        return np.full(np.shape(x), gx), np.full(np.shape(y), gy)


@dataclass(frozen=True)
class Rough(Terrain):
    """H = Σ_k a_k sin(kx_k x + ky_k y + φ_k), wavelengths in [λ_min, λ_max], RMS height ``rms``."""

    rms: float = 0.02          # m
    wavelength_min: float = 0.5  # m
    wavelength_max: float = 4.0  # m
    modes: int = 24
    seed: int = 0
    kind = "rough"
    _k: np.ndarray = field(init=False, repr=False, compare=False)
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _phi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        rng = np.random.default_rng(self.seed)
        lam = rng.uniform(self.wavelength_min, self.wavelength_max, self.modes)
        ang = rng.uniform(0.0, 2 * np.pi, self.modes)
        k = (2 * np.pi / lam)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        a = lam / lam.sum()  # longer waves larger, as on natural terrain
        a = a * self.rms / np.sqrt(0.5 * np.sum(a * a))
        object.__setattr__(self, "_k", k)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_phi", rng.uniform(0, 2 * np.pi, self.modes))

    def _arg(self, x, y):
        x = np.asarray(x, float)[..., None]
        y = np.asarray(y, float)[..., None]
        return self._k[:, 0] * x + self._k[:, 1] * y + self._phi

    def height(self, x, y):
        return np.sum(self._a * np.sin(self._arg(x, y)), axis=-1)

    def gradient(self, x, y):
        c = self._a * np.cos(self._arg(x, y))
        return np.sum(c * self._k[:, 0], axis=-1), np.sum(c * self._k[:, 1], axis=-1)


class HeightMap(Terrain):
    """Grid heights ``Z[i, j]`` at ``x = x0 + i·dx``, ``y = y0 + j·dy``; bicubic spline."""

    kind = "heightmap"

    def __init__(self, Z: np.ndarray, spacing: float | tuple[float, float], origin=(0.0, 0.0),
                 source: str = "<array>"):
        from scipy.interpolate import RectBivariateSpline

        Z = np.asarray(Z, dtype=float)
        if Z.ndim != 2 or min(Z.shape) < 4:
            raise TerrainError(f"{source}: terrain.file: height map must be a 2-D grid of at least "
                               f"4 × 4 samples, got shape {Z.shape}")
        if not np.all(np.isfinite(Z)):
            raise TerrainError(f"{source}: terrain.file: height map holds NaN or infinite values")
        dx, dy = (spacing, spacing) if np.isscalar(spacing) else spacing
        if not (dx > 0 and dy > 0):
            raise TerrainError(f"{source}: terrain.spacing: must be > 0, got {spacing}")
        self.Z, self.dx, self.dy, self.origin, self.source = Z, float(dx), float(dy), tuple(origin), source
        self.xs = origin[0] + dx * np.arange(Z.shape[0])
        self.ys = origin[1] + dy * np.arange(Z.shape[1])
        self._spline = RectBivariateSpline(self.xs, self.ys, Z, kx=3, ky=3, s=0)

    def _clip(self, x, y):
        return (np.clip(np.asarray(x, float), self.xs[0], self.xs[-1]),
                np.clip(np.asarray(y, float), self.ys[0], self.ys[-1]))

    def height(self, x, y):
        xc, yc = self._clip(x, y)
        return self._spline.ev(xc, yc)

    def gradient(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        xc, yc = self._clip(x, y)
        inside_x = (x >= self.xs[0]) & (x <= self.xs[-1])
        inside_y = (y >= self.ys[0]) & (y <= self.ys[-1])
        Hx = np.where(inside_x, self._spline.ev(xc, yc, dx=1), 0.0)
        Hy = np.where(inside_y, self._spline.ev(xc, yc, dy=1), 0.0)
        return Hx, Hy

    @classmethod
    def from_file(cls, path: str, spacing: float, origin=(0.0, 0.0), height_scale: float = 1.0):
        """``.npy`` (heights in m, times ``height_scale``) or greyscale ``.png`` (0..1 × scale);
        read through :func:`rover_sim.fileio.read_input` (a regular file, size-capped)."""
        import io

        from .fileio import InputError, max_bytes, read_input

        try:
            data = read_input(path, "terrain.file", max_bytes("heightmap"))
        except InputError as exc:
            raise TerrainError(str(exc)) from None
        ext = os.path.splitext(path)[1].lower()
        if ext not in (".npy", ".png"):
            raise TerrainError(f"{path}: terrain.file: unsupported height-map format '{ext}' "
                               "(use .npy or .png)")
        try:
            if ext == ".npy":
                Z = np.load(io.BytesIO(data), allow_pickle=False)
            else:
                import matplotlib.image as mpimg

                img = mpimg.imread(io.BytesIO(data), format="png")
                Z = img[..., :3].mean(axis=-1) if img.ndim == 3 else img
                Z = Z.T[:, ::-1]  # image rows run top to bottom (−y); columns along +x
        except MemoryError:
            raise TerrainError(f"{path}: terrain.file: height map too large to load") from None
        except Exception as exc:  # noqa: BLE001 - numpy's and PIL's readers: all bad data
            text = " ".join(str(exc).split())[:160] or type(exc).__name__
            raise TerrainError(f"{path}: terrain.file: cannot read height map ({text})") from None
        Z = np.asarray(Z)
        if np.iscomplexobj(Z):
            raise TerrainError(f"{path}: terrain.file: height map is complex ({Z.dtype}); heights "
                               "must be real numbers")
        if Z.dtype.kind not in "fiu":
            raise TerrainError(f"{path}: terrain.file: height map is not numeric ({Z.dtype})")
        return cls(np.asarray(Z, float) * height_scale, spacing, origin, source=path)
