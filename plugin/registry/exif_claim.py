"""The EXIF camera claim as open-set evidence: a file that names a camera nobody enrolled.

In a real case most photos come from cameras that were never enrolled, and most of
them say so: their EXIF names their own make and model. The picture and header tests
can only reject a stranger that differs from the enrolled cameras; a stranger of the
same maker and firmware family shares the enrolled camera's JPEG header (Kee, Johnson
& Farid 2011 report header collisions within a maker's line) and often its look. Naming
the nearest enrolled camera for such a file is the confident wrong attribution the
product must not make, whenever the claim is true, which is the common case.

So a file whose EXIF names a camera that matches no enrolled camera, neither the
examiner's name for it nor any name its reference photos carry, is attributed to
none of the enrolled cameras (``unknown_camera``), with that reason. The picture's
nearest enrolled camera stays in the match's details for the examiner: a forger who
renamed a photo to a camera that is not enrolled is not named, but not hidden either.
Without an EXIF camera (stripped, or never written) the claim is no evidence at all.
"""

from __future__ import annotations

from collections.abc import Iterable

from lensprint.plugin.registry.names import CameraName


class EnrolledNames:
    """The make/model keys under which the enrolled cameras are known.

    Parameters
    ----------
    names : iterable of CameraName
        The enrolled cameras' names and the EXIF names of their reference photos
        (an examiner may spell a camera otherwise than its firmware does).
    """

    def __init__(self, names: Iterable[CameraName]) -> None:
        self._keys = {name.key for name in names}

    def knows(self, name: CameraName) -> bool:
        """Whether ``name`` is the make/model of an enrolled camera (units aside)."""
        return name.key in self._keys


def unenrolled_claim(claimed: CameraName | None, enrolled: EnrolledNames) -> str | None:
    """The open-set reason when the file's EXIF names a camera that is not enrolled.

    Parameters
    ----------
    claimed : CameraName or None
        The camera the file's EXIF names (None without one).
    enrolled : EnrolledNames

    Returns
    -------
    str or None
        ``"EXIF names <camera>, which is not enrolled"``, or None when the file
        names no camera or an enrolled one.
    """
    if claimed is None or enrolled.knows(claimed):
        return None
    return f"EXIF names {claimed.display}, which is not enrolled"
