"""Translation for a given rotation by FFT cross-correlation of coarse images.

For rotation θ, B's pooled images are rotated about their centre into a square
canvas and correlated with A's (Carpin 2008, §3: translation by 2-D
correlation). The score of a shift ``s`` is

``C(s) = Σ_u [Â_occ(u) − w A_free(u)] B_occ(u − s) − w Σ_u A_occ(u) B_free(u − s)``

with ``Â_occ`` A's occupied image dilated by one cell: walls on walls count, walls
on the other map's free space count against. All three sums are computed at once
by the correlation theorem (OpenCV's real DFT), so a rotation costs two forward FFTs
and one inverse.

A second ranking adds free-on-free agreement, ``C(s) + v Σ_u A_free(u) B_free(u − s)``
(``v`` = :data:`FREE_WEIGHT`; one more inverse FFT). Wall correlation alone favours
placements where only the two maps' long outer walls touch (a wall on a wall, with
nothing of either map's free space to contradict it); shifts that also overlap the
two maps' free space are the ones the seed's acceptance index would rank, and the
peaks of both rankings are returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mrgs.fusion.prepare import MapView
from mrgs.geometry import FloatArray

__all__ = ["FREE_WEIGHT", "TranslationSearch"]

#: Weight of free-on-free agreement in the second ranking of shifts (see the module).
FREE_WEIGHT = 0.25

F32 = npt.NDArray[np.float32]


def _spectrum(img: np.ndarray, shape: tuple[int, int]) -> F32:
    """Real 2-D DFT of ``img`` zero-padded to ``shape`` (OpenCV's packed CCS layout)."""
    padded = np.zeros(shape, np.float32)
    padded[: img.shape[0], : img.shape[1]] = img
    return np.asarray(cv2.dft(padded), np.float32)


def _inverse(spec: F32) -> F32:
    """Real inverse of a packed spectrum (scaled)."""
    flags = cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE
    return np.asarray(cv2.dft(spec, flags=flags), np.float32)


def _times_conj(a: F32, b: F32) -> F32:
    """``a · conj(b)`` of two packed spectra (correlation, not convolution)."""
    return np.asarray(cv2.mulSpectrums(a, b, 0, conjB=True), np.float32)


@dataclass(frozen=True)
class Shift:
    """A correlation peak: pixel transform (coarse B pixels into coarse A pixels), score."""

    matrix: FloatArray
    score: float
    overlap_score: float


_LOWEST = np.float32(np.finfo(np.float32).min)


def _peaks(score: npt.NDArray[np.floating], valid: npt.NDArray[np.bool_], radius: int, k: int,
           ) -> npt.NDArray[np.intp]:
    """Flat indices of the ``k`` highest local maxima of ``score`` over ``valid`` shifts.

    A local maximum is the largest value of its ``(2r+1)²`` window, with wrap-around
    borders (the correlation is circular): a grey dilation in float32.
    """
    masked = np.where(valid, score, _LOWEST).astype(np.float32)
    padded = np.pad(masked, radius, mode="wrap")
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    local = cv2.dilate(padded, kernel)[radius:-radius, radius:-radius]
    idx = np.flatnonzero((masked >= local) & valid)
    out: npt.NDArray[np.intp] = idx[np.argsort(-masked.ravel()[idx])[:k]]
    return out


class TranslationSearch:
    """FFT translation search of B against A at a pooling factor.

    Args:
        a: View of map A.
        b: View of map B.
        factor: Pooling factor of both maps (cells per coarse pixel).
        conflict_weight: ``w`` in the score above.
    """

    def __init__(self, a: MapView, b: MapView, factor: int, conflict_weight: float) -> None:
        self.factor = factor
        self.w = conflict_weight
        occ_a, free_a = a.coarse(factor)
        occ_b, free_b = b.coarse(factor)
        self.b_occ = occ_b.astype(np.float32)
        self.b_free = free_b.astype(np.float32)
        hb, wb = occ_b.shape
        self.side = math.ceil(math.hypot(hb, wb)) + 2
        ha, wa = occ_a.shape
        self.a_shape = (ha, wa)
        self.shape = (cv2.getOptimalDFTSize(ha + self.side - 1),  # 2^a 3^b 5^c
                      cv2.getOptimalDFTSize(wa + self.side - 1))
        a_occ = occ_a.astype(np.float32)
        a_dil = cv2.dilate(a_occ, np.ones((3, 3), np.uint8))
        fa_dil = _spectrum(a_dil, self.shape)
        fa_free = _spectrum(free_a.astype(np.float32), self.shape)
        fa_occ = _spectrum(a_occ, self.shape)
        self.g1 = fa_dil - self.w * fa_free
        self.g2 = self.w * fa_occ
        self.g3 = FREE_WEIGHT * fa_free
        hf, wf = self.shape
        #: Shifts at which B's canvas overlaps A's image (the rest wrap around).
        self.valid = np.zeros(self.shape, bool)
        rows = np.r_[0:ha, hf - self.side + 1:hf]
        cols = np.r_[0:wa, wf - self.side + 1:wf]
        self.valid[np.ix_(rows, cols)] = True

    def rotation(self, theta: float) -> FloatArray:
        """Matrix rotating coarse B pixels by ``theta`` into the canvas (about its centre)."""
        hb, wb = self.b_occ.shape
        c, s = math.cos(theta), math.sin(theta)
        cb = np.array([(wb - 1) / 2.0, (hb - 1) / 2.0])
        cc = np.array([(self.side - 1) / 2.0, (self.side - 1) / 2.0])
        r = np.array([[c, -s], [s, c]])
        m = np.eye(3)
        m[:2, :2] = r
        m[:2, 2] = cc - r @ cb
        return m

    def search(self, theta: float, k: int, radius: int) -> list[Shift]:
        """Top-``k`` shifts for rotation ``theta``, peaks at least ``radius`` pixels apart.

        Returns:
            Shifts with the full coarse pixel transform ``u_A = M u_B``, best first.
        """
        m = self.rotation(theta)
        size = (self.side, self.side)
        rb_occ = cv2.warpAffine(self.b_occ, m[:2], size, flags=cv2.INTER_LINEAR)
        rb_free = cv2.warpAffine(self.b_free, m[:2], size, flags=cv2.INTER_LINEAR)
        fb_occ = _spectrum(rb_occ, self.shape)
        fb_free = _spectrum(rb_free, self.shape)
        walls = _inverse(_times_conj(self.g1, fb_occ) - _times_conj(self.g2, fb_free))
        free = _inverse(_times_conj(self.g3, fb_free))
        hf, wf = self.shape
        ha, wa = self.a_shape
        keep = _peaks(walls, self.valid, radius, k)
        extra = [int(i) for i in _peaks(walls + free, self.valid, radius, k)
                 if int(i) not in set(keep.tolist())]
        out: list[Shift] = []
        for flat in [*keep.tolist(), *extra]:
            i, j = divmod(int(flat), wf)
            dy = i if i < ha else i - hf
            dx = j if j < wa else j - wf
            t = np.eye(3)
            t[:2, 2] = (dx, dy)
            out.append(Shift(t @ m, float(walls[i, j]), float(walls[i, j] + free[i, j])))
        return out
