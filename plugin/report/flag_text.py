"""What each report flag (SPEC §2) tells the examiner, in words.

Used where the report speaks to a person rather than to a program: the demo's
closing lines and the HTML report's legend. The flag names themselves never
change; these sentences may.
"""

from __future__ import annotations

from typing import Any

FLAG_MEANINGS = {
    "exif_missing": "the file has no EXIF camera make/model, so nothing is claimed",
    "exif_model_mismatch": "the EXIF names one camera, the picture's own evidence another",
    "unknown_camera": "none of the enrolled cameras fits this file",
    "low_confidence": "the enrolled cameras cannot be told apart with confidence here",
    "edited_software": "the EXIF Software tag names an image editor",
    "datetime_inconsistent": "the EXIF dates contradict each other",
    "dimensions_unexpected": "the pixel size is not one the claimed camera writes",
    "focal_out_of_range": "the EXIF focal length is impossible for that camera's lens",
    "insufficient_lines": "too few straight lines to measure the lens distortion",
    "lensfun_inconsistent": "the measured lens distortion differs from lensfun's "
                            "calibration of the claimed camera",
    "quantization_mismatch": "the JPEG quantisation tables were never seen in the claimed "
                             "camera's reference photos",
    "header_mismatch": "the JPEG/EXIF structure was never seen in the claimed camera's "
                       "reference photos",
    "hash_changed": "the file's bytes changed since ingest",
}


def claimed_camera(row: dict[str, Any]) -> str | None:
    """The camera a report row's EXIF claims, as one name (``None`` without one)."""
    make, model = row.get("exif_make"), row.get("exif_model")
    if make and model and model.casefold().startswith(make.strip().casefold()):
        return model
    return " ".join(x for x in (make, model) if x) or None


def explain_flags(row: dict[str, Any]) -> list[str]:
    """One sentence per flag of a report row, with the row's own numbers where they help."""
    sentences = []
    for flag in row.get("flags") or []:
        meaning = FLAG_MEANINGS.get(flag, "see SPEC §2")
        if flag == "exif_model_mismatch" and row.get("predicted_camera"):
            meaning = (f"the EXIF claims {claimed_camera(row) or 'a camera'}, but the picture "
                       f"points to {row['predicted_camera']} (p = {row['probability']:.2f} "
                       "among the enrolled cameras)")
        if flag == "unknown_camera":  # which evidence rejected it, when scoring said
            stated = next((r.removeprefix("unknown_camera: ")
                           for r in row.get("attribution_reasons") or ()
                           if r.startswith("unknown_camera: ")), None)
            meaning = f"{meaning} ({stated})" if stated else meaning
        sentences.append(f"{flag}: {meaning}")
    return sentences


# The Match.details key (plugin.scoring) that holds the reason for each flag it raises.
_REASON_OF_FLAG = {
    "exif_model_mismatch": "exif_model_check",
    "quantization_mismatch": "quantization_check",
    "header_mismatch": "header_check",
    "focal_out_of_range": "predicted_focal_check",
}


_FILE_EVIDENCE = ("header signature", "EXIF camera claim")


def _basis_without_picture(details: dict[str, Any]) -> str:
    found = [b for b in _FILE_EVIDENCE if b in (details.get("open_set_basis") or ())]
    if not found:
        return "nothing: no open-set evidence"
    return f"the {' and the '.join(found)}" + (" alone" if len(found) == 1 else "")


def attribution_reasons(flags: list[str], details: dict[str, Any] | None) -> list[str]:
    """Why a match reads as it does, in the words scoring stored with it.

    Parameters
    ----------
    flags : list of str
        The match's flags.
    details : dict or None
        ``Match.details`` as `plugin.scoring` writes it.

    Returns
    -------
    list of str
        In order: why nothing could be scored; the open-set verdict (the group
        that rejected the photo, or the conformal p with which the picture fits the
        predicted camera); the evidence behind each mismatch flag raised; a zoom
        interval scored with the camera's pooled profile. Empty when nothing was
        stored (a match of an older scoring).
    """
    details = details or {}
    reasons = []
    if details.get("reason"):
        reasons.append(str(details["reason"]))
    p = details.get("open_set_p")
    if details.get("open_set"):
        reasons.append(f"unknown_camera: {details['open_set']}")
    elif details.get("picture_can_reject") is False and "unknown_camera" not in flags:
        reasons.append("open set: too few references for the picture's test to reject "
                       f"anything; the verdict rests on {_basis_without_picture(details)}")
    elif isinstance(p, int | float) and "unknown_camera" not in flags:
        reasons.append(f"open set: the picture fits the predicted camera (p = {p:.3g})")
    for flag, key in _REASON_OF_FLAG.items():
        if flag in flags and details.get(key):
            reasons.append(f"{flag}: {details[key]}")
    if details.get("zoom_profile_pooled"):
        reasons.append(f"zoom profile: {details['zoom_profile_pooled']}")
    return reasons


def open_set_line(rows: list[dict[str, Any]]) -> str | None:
    """One line on what the open-set verdicts of `rows` rest on: the evidence
    tested (over the rows) and how many rows the picture's test could not have
    rejected (too few references); None when no row was scored."""
    scored = [r for r in rows if r.get("open_set_basis")]
    if not scored:
        return None
    basis = sorted({b for r in scored for b in r["open_set_basis"]},
                   key=lambda b: (b != "header signature", b))
    blind = sum(r.get("open_set_can_reject") is False for r in scored)
    line = f"open set tested by: {', '.join(basis)}"
    if blind:
        line += (f"; for {blind} of {len(scored)} files the picture's test had too few "
                 "references to reject")
    return line
