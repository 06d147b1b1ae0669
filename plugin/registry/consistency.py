"""Consistency decisions between what a file claims (EXIF, JPEG tables) and what
its picture shows. Pure functions; each returns a `Check` that keeps "no decision
possible" apart from "consistent" and "inconsistent".

- `exif_model_mismatch`: EXIF names an enrolled camera, the classifier is
  confident of another enrolled camera.
- `lensfun_inconsistent`: measured k1, k2 incompatible with lensfun's calibration
  of the EXIF model at the EXIF focal length, compared in pixels at the worst
  radius.
- `quantization_mismatch`: JPEG quantisation tables unlike every table set seen
  in the claimed camera's reference images (a camera's firmware uses a small,
  fixed family of tables; Farid 2006, "Digital image ballistics from JPEG
  quantization", Dartmouth TR2006-583).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from enum import StrEnum

from lensprint.plugin.registry.names import CameraName, same_camera
from lensprint.worker.analysis import lensfun_check
from lensprint.worker.analysis.lensfun_check import compare_with_lensfun

# A probability the classifier must reach before its top answer may contradict EXIF
# (used when the claimed camera's own probability is not given).
DEFAULT_MISMATCH_PROBABILITY = 0.9
# The picture contradicts EXIF when the claimed camera's calibrated probability is
# below this. Measured on held-out simulated images (bench/identify.py --quick
# --seed 77: five cameras, 16 reference images each, 800x600): with so few
# reference images the sigmoid-calibrated top probability rarely reaches 0.9, and
# "top camera >= 0.9" caught 0 % (all features, zoom profiles) and 44 %
# (distortion) of forged claims; "claimed camera below 0.05" caught 61 % and 80 %
# while flagging 2.1 % and 1.0 % of genuine images.
DEFAULT_MAX_CLAIMED_PROBABILITY = 0.05
# With the file's header contradicting the claimed camera, the picture must not
# favour the claim either: its closed-set probability of the claimed camera below
# this (the picture's top answer is then another camera or none).
DEFAULT_MAX_PICTURE_SUPPORT = 0.5
DEFAULT_LENSFUN_RELATIVE_FLOOR = lensfun_check.DEFAULT_RELATIVE_FLOOR
DEFAULT_LENSFUN_ABSOLUTE_FLOOR_PX = lensfun_check.DEFAULT_ABSOLUTE_FLOOR_PX
DEFAULT_LENSFUN_SIGMAS = lensfun_check.DEFAULT_SIGMAS


class CheckStatus(StrEnum):
    """Outcome of a consistency check."""

    CONSISTENT = "consistent"
    INCONSISTENT = "inconsistent"
    NOT_APPLICABLE = "not_applicable"


@dataclass(frozen=True)
class Check:
    """One consistency decision.

    Attributes
    ----------
    status : CheckStatus
    reason : str
        Human-readable why, for the report.
    """

    status: CheckStatus
    reason: str

    @property
    def flagged(self) -> bool:
        """Whether the report gets the check's flag."""
        return self.status is CheckStatus.INCONSISTENT


def exif_model_mismatch(
    exif_camera: CameraName | None,
    enrolled: Sequence[CameraName],
    predicted: CameraName | None,
    probability: float | None,
    min_probability: float = DEFAULT_MISMATCH_PROBABILITY,
    rejected_as_unknown: bool = False,
    claimed_probability: float | None = None,
    max_claimed_probability: float = DEFAULT_MAX_CLAIMED_PROBABILITY,
) -> Check:
    """EXIF names an enrolled camera but the picture is confidently another one.

    Parameters
    ----------
    exif_camera : CameraName or None
        Camera named by EXIF make/model.
    enrolled : sequence of CameraName
        Cameras the classifier knows.
    predicted : CameraName or None
        The classifier's top camera; None when unscorable.
    probability : float or None
        Its calibrated probability.
    min_probability : float
        Confidence needed to contradict EXIF.
    rejected_as_unknown : bool
        Open-set rejection of the prediction: then no enrolled camera fits, so the
        picture says nothing about which enrolled camera it is.
    claimed_probability : float, optional
        Calibrated probability of the EXIF camera (summed over its enrolled
        units). When given, the check is "the claimed camera is improbable"
        (below `max_claimed_probability`) instead of "the top camera reaches
        `min_probability`": the measured reason is at
        `DEFAULT_MAX_CLAIMED_PROBABILITY`.
    max_claimed_probability : float

    Returns
    -------
    Check
    """
    if exif_camera is None:
        return Check(CheckStatus.NOT_APPLICABLE, "no EXIF camera")
    if not any(same_camera(exif_camera, c) for c in enrolled):
        return Check(CheckStatus.NOT_APPLICABLE, f"{exif_camera.display} is not enrolled")
    if predicted is None or probability is None or rejected_as_unknown:
        return Check(CheckStatus.NOT_APPLICABLE, "no confident prediction among enrolled cameras")
    if same_camera(exif_camera, predicted):
        return Check(CheckStatus.CONSISTENT, f"picture matches {predicted.display}")
    if claimed_probability is not None:
        confident = claimed_probability < max_claimed_probability
        evidence = f"p={probability:.2f}; {exif_camera.display} p={claimed_probability:.3f}"
    else:
        confident = probability >= min_probability
        evidence = f"p={probability:.2f}"
    if not confident:
        return Check(
            CheckStatus.CONSISTENT,
            f"picture leans to {predicted.display} ({evidence}) but not confidently",
        )
    return Check(
        CheckStatus.INCONSISTENT,
        f"EXIF says {exif_camera.display}, picture says {predicted.display} ({evidence})",
    )


def exif_claim_contradicted(
    picture: Check,
    header_checks: Sequence[Check],
    claimed_picture_probability: float | None,
    max_picture_support: float = DEFAULT_MAX_PICTURE_SUPPORT,
) -> Check:
    """``exif_model_mismatch`` from all the evidence against an EXIF claim.

    The claim is contradicted when the file's own encoding (quantisation tables,
    header signature; Kee, Johnson & Farid 2011) is unlike every reference of the
    claimed camera *and* the picture does not favour the claim (its closed-set
    probability of the claimed camera below `max_picture_support`).  When the
    encoding matches the claimed camera, the picture alone does not contradict it
    (on real photos it is confidently wrong now and then; the reason keeps what it
    said).  Only when no encoding check could decide (no header learned, not a
    JPEG) does the picture decide alone (`picture`, from `exif_model_mismatch`).

    Parameters
    ----------
    picture : Check
        `exif_model_mismatch` on the picture's closed-set probabilities.
    header_checks : sequence of Check
        Header-signature and quantisation checks of the claimed camera.
    claimed_picture_probability : float or None
        The picture's closed-set probability of the claimed camera; None when the
        picture could not be scored.
    max_picture_support : float

    Returns
    -------
    Check
    """
    against = [c.reason for c in header_checks if c.flagged]
    if not against:
        decided = [c for c in header_checks if c.status is CheckStatus.CONSISTENT]
        if picture.flagged and decided:
            return Check(CheckStatus.CONSISTENT,
                         f"{picture.reason}, but {decided[0].reason}")
        return picture
    if claimed_picture_probability is None:
        return Check(CheckStatus.NOT_APPLICABLE,
                     f"{'; '.join(against)}; the picture could not be scored")
    if claimed_picture_probability >= max_picture_support:
        return Check(CheckStatus.CONSISTENT,
                     f"{'; '.join(against)}, but the picture favours the claimed camera "
                     f"(p={claimed_picture_probability:.2f})")
    return Check(CheckStatus.INCONSISTENT,
                 f"{'; '.join(against)}; the picture gives the claimed camera "
                 f"p={claimed_picture_probability:.2f} ({picture.reason})")


@dataclass(frozen=True)
class LensfunComparison:
    """Measured versus lensfun distortion, in pixels at the worst radius.

    Attributes
    ----------
    check : Check
    worst_radius : float or None
        Half-diagonal units.
    difference_px : float or None
        |Δk1 r³ + Δk2 r⁵| × half-diagonal at `worst_radius`.
    tolerance_px : float or None
    """

    check: Check
    worst_radius: float | None = None
    difference_px: float | None = None
    tolerance_px: float | None = None

    @property
    def flagged(self) -> bool:
        return self.check.flagged


def lensfun_inconsistent(
    k1: float | None,
    k2: float | None,
    k1_std: float | None,
    k2_std: float | None,
    lensfun_k: tuple[float, float] | None,
    half_diagonal_px: float,
    sigmas: float = DEFAULT_LENSFUN_SIGMAS,
    relative_floor: float = DEFAULT_LENSFUN_RELATIVE_FLOOR,
    absolute_floor_px: float = DEFAULT_LENSFUN_ABSOLUTE_FLOOR_PX,
) -> LensfunComparison:
    """Whether measured distortion disagrees with lensfun's calibration, as a `Check`.

    The comparison is :func:`lensprint.worker.analysis.lensfun_check.compare_with_lensfun`
    (pixels at the worst radius, tolerance from the stds and two floors); this adds
    the "no decision" cases: no lensfun calibration (``lensfun_k`` None) or no
    measured k (``k1``/``k2`` None).
    """
    if not half_diagonal_px > 0:
        raise ValueError("half_diagonal_px: must be > 0")
    if lensfun_k is None:
        return LensfunComparison(Check(CheckStatus.NOT_APPLICABLE, "lensfun has no calibration"))
    if k1 is None or k2 is None:
        return LensfunComparison(Check(CheckStatus.NOT_APPLICABLE, "distortion not measured"))
    agreement = compare_with_lensfun(
        k1, k2, k1_std, k2_std, lensfun_k, half_diagonal_px, sigmas=sigmas,
        relative_floor=relative_floor, absolute_floor_px=absolute_floor_px)
    status = CheckStatus.CONSISTENT if agreement.consistent else CheckStatus.INCONSISTENT
    return LensfunComparison(Check(status, agreement.describe()), agreement.worst_radius,
                             agreement.difference_px, agreement.tolerance_px)


QuantizationTables = tuple[tuple[int, ...], ...]


def quantization_mismatch(
    image_tables: QuantizationTables | None,
    reference_table_sets: Collection[QuantizationTables] | None,
) -> Check:
    """Whether an image's JPEG quantisation tables match none of the claimed
    camera's reference images.

    Parameters
    ----------
    image_tables : tuple of tuple of int, or None
        The image's tables (64 ints each, in table-id order); None for a
        non-JPEG or a file without DQT.
    reference_table_sets : collection of table sets, or None
        Every table set seen in the claimed camera's reference images; None when
        the claimed camera is not enrolled (no decision, not a mismatch).

    Returns
    -------
    Check
    """
    if reference_table_sets is None:
        return Check(CheckStatus.NOT_APPLICABLE, "claimed camera not enrolled")
    if image_tables is None:
        return Check(CheckStatus.NOT_APPLICABLE, "image has no JPEG quantisation tables")
    references = {_as_table_set(t) for t in reference_table_sets}
    if not references:
        return Check(CheckStatus.NOT_APPLICABLE, "no JPEG reference images of claimed camera")
    if _as_table_set(image_tables) in references:
        return Check(CheckStatus.CONSISTENT, "tables seen in the reference images")
    return Check(
        CheckStatus.INCONSISTENT,
        f"tables differ from all {len(references)} table set(s) of the reference images",
    )


def _as_table_set(tables: Sequence[Sequence[int]]) -> QuantizationTables:
    """Hashable, order-preserving form (lists from JSON columns become tuples)."""
    return tuple(tuple(int(v) for v in table) for table in tables)
