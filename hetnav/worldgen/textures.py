"""Procedural, seeded textures for floors, walls and obstacles.

A :class:`~hetnav.worldgen.spec.TextureSpec` names a pattern, two colours, the size in metres
of one texture tile and a seed. :func:`render_texture` turns it into a ``(S, S, 3) uint8``
image, deterministic to the byte. Every pattern carries fine-grained noise as well, because
stereo and monocular depth learning need image texture everywhere: a perfectly flat colour
gives the photometric loss nothing to match.
"""

from __future__ import annotations

import hashlib

import numpy as np

from hetnav.worldgen.spec import TextureSpec

__all__ = ["TEXTURE_SIZE_PX", "render_texture", "texture_key"]

TEXTURE_SIZE_PX = 128


def texture_key(t: TextureSpec) -> str:
    """A short content hash of a texture spec (file name of its cached PNG)."""
    return hashlib.sha256(repr(t.to_dict()).encode()).hexdigest()[:16]


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth periodic value noise in [0, 1] with ``cells`` lattice cells per side."""
    lattice = rng.random((cells, cells))
    t = np.arange(size) * cells / size
    i0 = np.floor(t).astype(int)
    f = t - i0
    f = f * f * (3 - 2 * f)  # smoothstep
    i1 = (i0 + 1) % cells
    a = lattice[np.ix_(i0, i0)]
    b = lattice[np.ix_(i0, i1)]
    c = lattice[np.ix_(i1, i0)]
    d = lattice[np.ix_(i1, i1)]
    fy, fx = f[:, None], f[None, :]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def render_texture(t: TextureSpec, size: int = TEXTURE_SIZE_PX) -> np.ndarray:
    """``(size, size, 3) uint8`` image of texture ``t`` (tileable)."""
    rng = np.random.default_rng(np.random.SeedSequence(entropy=t.seed, spawn_key=(7,)))
    yy, xx = np.mgrid[0:size, 0:size]
    u, v = xx / size, yy / size
    if t.pattern == "plain":
        mix = np.zeros((size, size))
    elif t.pattern == "checker":
        mix = ((np.floor(u * 2) + np.floor(v * 2)) % 2).astype(float)
    elif t.pattern == "tiles":
        n = 4
        gu, gv = (u * n) % 1.0, (v * n) % 1.0
        grout = (gu < 0.06) | (gv < 0.06)
        tile_shade = rng.random((n, n))[np.floor(v * n).astype(int), np.floor(u * n).astype(int)]
        mix = np.where(grout, 1.0, 0.25 * tile_shade)
    elif t.pattern == "stripes":
        n = int(rng.integers(3, 7))
        mix = (np.floor(u * 2 * n) % 2).astype(float)
    elif t.pattern == "planks":
        n = 4
        row = np.floor(v * n).astype(int)
        offs = rng.random(n)[row]
        seam_u = ((u + offs) * 2) % 1.0 < 0.03
        seam_v = (v * n) % 1.0 < 0.05
        grain = _value_noise(rng, size, 16)
        mix = np.where(seam_u | seam_v, 1.0, 0.35 * grain + 0.3 * rng.random(n)[row])
    elif t.pattern == "noise":
        mix = 0.6 * _value_noise(rng, size, 4) + 0.4 * _value_noise(rng, size, 16)
    else:  # pragma: no cover - validated by the spec
        raise ValueError(f"unknown texture pattern {t.pattern!r}")
    a = np.asarray(t.color_a, dtype=np.float64)
    b = np.asarray(t.color_b, dtype=np.float64)
    img = a[None, None, :] * (1.0 - mix[..., None]) + b[None, None, :] * mix[..., None]
    # fine texture everywhere: mid-frequency blotches and per-pixel grain
    blotch = _value_noise(rng, size, 32) - 0.5
    grain = rng.random((size, size)) - 0.5
    img = img * (1.0 + 0.18 * blotch[..., None] + 0.10 * grain[..., None])
    return np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)
