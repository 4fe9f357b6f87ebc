"""The seed's method (Carpin 2008): Hough-spectrum rotations, FFT translations."""

from __future__ import annotations

import math

from mrgs.fusion.hough import hough_spectrum, rotation_candidates
from mrgs.fusion.pair import Pair
from mrgs.fusion.translate import TranslationSearch
from mrgs.fusion.types import Hypothesis

__all__ = ["hough_hypotheses"]


def hough_hypotheses(pair: Pair) -> list[Hypothesis]:
    """Hypotheses of the Hough-spectrum method, best correlation first.

    Every rotation candidate φ of the spectra's cross-correlation is tried as φ
    and φ + π (the spectrum's period is π); for each, the best translation peaks
    of the coarse FFT correlation become hypotheses. The shifts are ordered by
    alternating the wall-correlation ranking and the ranking that adds free-space
    overlap (:class:`mrgs.fusion.translate.TranslationSearch`), so that the refined
    top few hold the best of both.
    """
    cfg = pair.config
    key = ("hough", cfg.hough_angles, cfg.seed)
    spec_a = pair.a.memo(key, lambda: hough_spectrum(pair.a.pixels, cfg.hough_angles, cfg.seed))
    spec_b = pair.b.memo(key, lambda: hough_spectrum(pair.b.pixels, cfg.hough_angles, cfg.seed))
    rotations = rotation_candidates(spec_a, spec_b, cfg.rotation_peaks)
    search = TranslationSearch(pair.a, pair.b, pair.factor, cfg.conflict_weight)
    radius = max(1, round(cfg.distinct_distance / (pair.factor * pair.resolution)))
    shifts = [shift for phi, _ in rotations for theta in (phi, phi + math.pi)
              for shift in search.search(theta, cfg.translation_peaks, radius)]
    by_walls = sorted(shifts, key=lambda s: -s.score)
    by_overlap = sorted(shifts, key=lambda s: -s.overlap_score)
    out: list[Hypothesis] = []
    seen: set[int] = set()
    for pair_of in zip(by_walls, by_overlap, strict=True):
        for shift in pair_of:
            if id(shift) not in seen:
                seen.add(id(shift))
                out.append(Hypothesis(pair.coarse_to_world(shift.matrix), "hough", shift.score))
    return out
