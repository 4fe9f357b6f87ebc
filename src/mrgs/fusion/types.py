"""Value types of map fusion: configuration, hypotheses, alignments, merged maps."""

from __future__ import annotations

from dataclasses import dataclass

from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid

__all__ = ["Alignment", "FusionConfig", "Hypothesis", "Merged"]


@dataclass(frozen=True)
class FusionConfig:
    """Tuning of alignment and verification.

    Verification (:func:`mrgs.fusion.verify.decide`) judges tolerant wall evidence
    (walls match within two cells; isolated specks are noise) and how far the best
    hypothesis stands above this pair's own distinct runner-ups, with the seed's
    acceptance index ω kept only as a floor. The thresholds were chosen on the
    seed-maps source and the tune/check logs and maps of ``mrgs bench fusion``; the
    *holdout* source was never used for it (docs/design.md, "Fusion verification").

    Attributes:
        min_acceptance: Floor on the acceptance index ω = agr / (agr + dis) (seed §2.2.3).
        min_overlap: Lowest overlap (share of the smaller map's known cells that fall on
            cells known in the other map) accepted.
        min_margin: Lowest relative margin ``1 - E2 / E1`` of the best hypothesis' net
            wall evidence ``E1`` over the best *distinct* runner-up's ``E2``.
        min_wall_length: Least length of matched wall (metres): matched wall cells
            (within two cells of the other map's walls) times the resolution.
        min_consistency: Lowest ``matched / (matched + conflicts)``: the share of wall
            evidence that agrees rather than lands on the other map's free space.
        min_evidence: Least net wall evidence ``(matched - conflicts)`` in metres; also
            the least lead ``E1 - E2`` of the best hypothesis over the best distinct
            runner-up (a small map's best may stand 40 % above a rival by 2 m of wall).
        min_constraint: Least wall length (metres) constraining the translation in its
            weakest direction (point-to-line information, see
            :func:`mrgs.fusion.refine.point_to_line`): rejects straight corridors,
            along which a shift is not observable.
        distinct_distance: Two hypotheses are distinct when some corner of B's known
            bounding box moves by more than this many metres between them.
        hough_angles: Number of Hough angle bins over ``[0, pi)``.
        rotation_peaks: Rotation candidates taken from the Hough cross-correlation
            (each is tried as θ and θ + π).
        translation_peaks: Translation peaks kept per rotation candidate.
        refine_top: Hypotheses refined by ICP and scored at full resolution.
        coarse_cells: Target size (cells) of the larger coarse image for the FFT search.
        icp_iterations: ICP iterations per refined hypothesis.
        icp_points: Most occupied points of B used by ICP.
        conflict_weight: Weight of occupied/free conflicts in the translation score.
        feature_max_hypotheses: Rigid RANSAC models kept by the feature method.
        seed: Seed of the random generators (RANSAC, subsampling): results are deterministic.
        track_hysteresis: :func:`mrgs.fusion.track.track` re-verifies a transform that
            already passed the full verification with ``min_acceptance`` and
            ``min_consistency`` lowered by this much, so that a pair scoring right at
            a threshold does not flip between tracked and realigned on every update.
    """

    min_acceptance: float = 0.85
    track_hysteresis: float = 0.005
    min_overlap: float = 0.10
    min_margin: float = 0.4
    min_wall_length: float = 6.0
    min_consistency: float = 0.65
    min_evidence: float = 5.0
    min_constraint: float = 1.0
    distinct_distance: float = 1.0
    hough_angles: int = 360
    rotation_peaks: int = 4
    translation_peaks: int = 3
    refine_top: int = 6
    coarse_cells: int = 200
    icp_iterations: int = 20
    icp_points: int = 2500
    conflict_weight: float = 0.5
    feature_max_hypotheses: int = 4
    seed: int = 0


@dataclass(frozen=True)
class Hypothesis:
    """A candidate transform of B's world frame into A's world frame, with its scores.

    Attributes:
        transform: ``p_A = R(theta) p_B + (x, y)`` in metres and radians.
        source: Which method proposed it (``"hough"``, ``"features"``).
        prior: The proposing method's own score (larger is better; not comparable
            across methods).
    """

    transform: Pose2
    source: str
    prior: float = 0.0


@dataclass(frozen=True)
class Alignment:
    """The outcome of :func:`mrgs.fusion.align`.

    Attributes:
        transform: Maps B's world frame into A's world frame:
            ``p_A = R(theta) p_B + (x, y)``.
        accepted: Whether verification accepted the transform.
        acceptance: ω = agr / (agr + dis) over cells known in both maps (seed §2.2.3;
            free ``<= 25``, occupied ``>= 65``), evaluated on A's cells.
        overlap: Cells known in both maps (B resampled onto A's cells) divided by the
            known cells of the smaller map: 1.0 when the smaller map lies wholly on
            the other's known area. Symmetric in A and B.
        margin: ``1 - max(q2, 0) / q1`` with ``q = matched wall cells - 2 x conflicts``
            (:class:`mrgs.fusion.verify.PlacementStats`), ``q1`` of the best hypothesis and
            ``q2`` of the best *distinct* one (some corner of B's known box moves more
            than ``distinct_distance``); 1.0 when there is none, 0.0 when ``q1 <= 0``.
        method: The method that produced the transform.
        reason: ``""`` when accepted, otherwise why it was rejected.
        candidates: Number of hypotheses evaluated.
    """

    transform: Pose2
    accepted: bool
    acceptance: float
    overlap: float
    margin: float
    method: str
    reason: str
    candidates: int

    def as_dict(self) -> dict[str, object]:
        """The JSON form printed by ``mrgs align --json``."""
        t = self.transform
        return {
            "x": t.x, "y": t.y, "theta": t.theta, "accepted": self.accepted,
            "acceptance": self.acceptance, "overlap": self.overlap, "margin": self.margin,
            "method": self.method, "reason": self.reason, "candidates": self.candidates,
        }


@dataclass(frozen=True)
class Merged:
    """The result of :func:`mrgs.fusion.merge`.

    Attributes:
        grid: The merged grid. Its world frame is A's world frame.
        transform_a: Maps A's world frame into the merged grid's world frame (identity).
        transform_b: Maps B's world frame into the merged grid's world frame.
    """

    grid: OccupancyGrid
    transform_a: Pose2
    transform_b: Pose2
