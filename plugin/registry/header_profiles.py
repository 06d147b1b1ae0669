"""What each enrolled camera's firmware writes: header-signature profiles.

A camera's JPEG header signature (`lensprint.worker.analysis.header_signature`;
Kee, Johnson & Farid 2011) is learned from its reference images: for each
component, the set of values its references show.  Not every component is fixed
by the firmware: Nikon bodies adapt their quantisation tables to the picture,
several phones optimise their Huffman tables per photo, and the thumbnail's
tables follow the main image's.  A component is *stable* for a camera when every
reference's value was also seen in another reference, i.e. the Good-Turing
estimate of the chance that a new photo shows an unseen value (singletons / n;
Good 1953, "The population frequencies of species and the estimation of
population parameters", Biometrika 40, doi:10.1093/biomet/40.3-4.237) is zero.
Only stable components are compared; a component that varies says nothing.

A photo *fits* a camera's profile when every stable component's value is among
the values the references showed, and *contradicts* it otherwise (the differing
components are named).  With no JPEG reference, or no signature on the photo,
no decision is made: "not enrolled" and "no signature" stay apart from "mismatch".
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from lensprint.plugin.registry.consistency import Check, CheckStatus
from lensprint.worker.analysis.header_signature import HEADER_COMPONENTS

# Fewer references than this learn no profile: with one photo every component
# would count as unstable (a singleton), so no decision could be made anyway.
MIN_REFERENCES = 2
# Good-Turing missing mass above which a component is not compared (0: every
# reference's value must recur among the other references).
DEFAULT_MAX_MISSING_MASS = 0.0
_ABSENT = "(absent)"
# Closed-set probabilities are floored at this before conditioning on the header.
PROBABILITY_FLOOR = 1e-6


@dataclass(frozen=True)
class HeaderProfile:
    """One camera's learned header signature.

    Attributes
    ----------
    n_images : int
        References with a signature (JPEG files).
    values : dict of str to frozenset of str
        Stable component -> every value its references showed.
    unstable : tuple of str
        Components whose value varied between references (not compared).
    """

    n_images: int
    values: Mapping[str, frozenset[str]]
    unstable: tuple[str, ...]

    def differing(self, signature: Mapping[str, str]) -> tuple[str, ...]:
        """Stable components whose value in `signature` no reference showed."""
        return tuple(c for c in HEADER_COMPONENTS if c in self.values
                     and signature.get(c, _ABSENT) not in self.values[c])


def learn_header_profile(
    signatures: Sequence[Mapping[str, str] | None],
    max_missing_mass: float = DEFAULT_MAX_MISSING_MASS,
) -> HeaderProfile | None:
    """Learn a camera's profile from its references' signatures.

    Parameters
    ----------
    signatures : sequence of mapping or None
        One per reference image; None for a non-JPEG reference (ignored).
    max_missing_mass : float
        Largest Good-Turing estimate (singleton values / references) at which a
        component still counts as stable.

    Returns
    -------
    HeaderProfile or None
        None with fewer than `MIN_REFERENCES` signatures.
    """
    known = [s for s in signatures if s]
    if len(known) < MIN_REFERENCES:
        return None
    values: dict[str, frozenset[str]] = {}
    unstable: list[str] = []
    for component in HEADER_COMPONENTS:
        seen = Counter(s.get(component, _ABSENT) for s in known)
        singletons = sum(1 for count in seen.values() if count == 1)
        if singletons / len(known) <= max_missing_mass:
            values[component] = frozenset(seen)
        else:
            unstable.append(component)
    return HeaderProfile(len(known), values, tuple(unstable))


def header_check(signature: Mapping[str, str] | None, profile: HeaderProfile | None,
                 camera: str) -> tuple[Check, tuple[str, ...]]:
    """Whether a photo's header signature fits `camera`'s profile.

    Parameters
    ----------
    signature : mapping or None
        The photo's components; None for a non-JPEG file or an old analysis.
    profile : HeaderProfile or None
        None when the camera is not enrolled or has too few JPEG references.
    camera : str
        Display name, for the reason.

    Returns
    -------
    check : Check
        INCONSISTENT when a stable component differs; NOT_APPLICABLE when no
        decision is possible (the reason says why).
    differing : tuple of str
        The components that differ (empty unless INCONSISTENT).
    """
    if profile is None:
        return Check(CheckStatus.NOT_APPLICABLE,
                     f"{camera}: no header signature learned (not enrolled or too few JPEG "
                     "references)"), ()
    if signature is None:
        return Check(CheckStatus.NOT_APPLICABLE, "file has no JPEG header signature"), ()
    if not profile.values:
        return Check(CheckStatus.NOT_APPLICABLE,
                     f"{camera}: no header component is stable over its "
                     f"{profile.n_images} references"), ()
    differing = profile.differing(signature)
    if differing:
        return Check(CheckStatus.INCONSISTENT,
                     f"header {', '.join(differing)} unlike all {profile.n_images} "
                     f"references of {camera}"), differing
    return Check(CheckStatus.CONSISTENT,
                 f"header matches {camera} on {', '.join(sorted(profile.values))}"), ()


@dataclass(frozen=True)
class HeaderFilter:
    """Closed-set probabilities conditioned on the header evidence.

    Attributes
    ----------
    probabilities : dict of str to float
        Renormalised over the cameras the header does not contradict (all zero
        when it contradicts every one).
    excluded : dict of str to tuple of str
        Camera label -> the components that contradict it.
    fits_none : bool
        The header contradicts every enrolled camera.
    """

    probabilities: dict[str, float]
    excluded: dict[str, tuple[str, ...]]
    fits_none: bool


def condition_on_header(probabilities: Mapping[str, float],
                        checks: Mapping[str, tuple[Check, tuple[str, ...]]]) -> HeaderFilter:
    """Give zero probability to the cameras whose header profile the file contradicts.

    A stable component's value that none of a camera's references showed has, by
    the Good-Turing estimate the profile was learned with, likelihood ~0 under that
    camera, so conditioning removes the camera and renormalises the rest (the
    header is a hard filter, Kee et al. 2011 §IV's "no match in the database").

    Parameters
    ----------
    probabilities : mapping
        Camera label -> closed-set probability.
    checks : mapping
        Camera label -> `header_check` result; labels without a check are kept.

    Returns
    -------
    HeaderFilter
    """
    excluded = {label: differing for label, (check, differing) in checks.items()
                if check.flagged and label in probabilities}
    # A closed-set probability of exactly 0 is the product rule's underflow, not
    # evidence: floored, so a camera the header fits alone is not lost to it.
    kept = {label: (0.0 if label in excluded else max(float(p), PROBABILITY_FLOOR))
            for label, p in probabilities.items()}
    total = sum(kept.values())
    if total > 0:
        kept = {label: p / total for label, p in kept.items()}
    return HeaderFilter(kept, excluded, fits_none=len(excluded) == len(probabilities))
