"""Enrollment: the files of a reference case become known-source images of a camera."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.cases import case_named
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.registry.names import CameraName, parse_camera_argument
from lensprint.schema.database import transaction
from lensprint.schema.evidence import CaseItem
from lensprint.schema.registry import Camera, ReferenceImage


def camera_name_key(name: CameraName) -> str:
    """The stored form of a camera's normalised make/model key."""
    return "|".join(name.key)


def parse_camera(text: str, unit: str | None) -> CameraName:
    """The examiner's ``"MAKE MODEL"`` as a normalised name (user error if unusable)."""
    try:
        return parse_camera_argument(text, unit=unit)
    except ValueError as exc:
        raise LensprintError(f"--camera {text!r}: {exc}") from None


def reference_case_name(name: CameraName) -> str:
    """The case that holds a camera's reference images."""
    return f"reference: {name.display}" + (f" [{name.unit}]" if name.unit else "")


def get_or_create_camera(session: Session, name: CameraName) -> Camera:
    """The registry row of ``name`` (make/model/unit), created on first enrollment."""
    key, unit = camera_name_key(name), name.unit or ""
    camera = session.scalar(select(Camera).where(Camera.name_key == key, Camera.unit == unit))
    if camera is None:
        camera = Camera(make=name.make, model=name.model, unit=unit, display=name.display,
                        name_key=key)
        session.add(camera)
        session.flush()
    return camera


def link_reference_images(factory: sessionmaker[Session], name: CameraName) -> int:
    """Make every file of the camera's reference case one of its reference images.

    Returns the number of reference images the camera has afterwards.
    """
    with transaction(factory) as session:
        camera = get_or_create_camera(session, name)
        case = case_named(session, reference_case_name(name))
        if case is None:
            return 0
        linked = set(session.scalars(select(ReferenceImage.file_id)
                                     .where(ReferenceImage.camera_id == camera.id)))
        for file_id, path in session.execute(select(CaseItem.file_id, CaseItem.source_path)
                                             .where(CaseItem.case_id == case.id)
                                             .order_by(CaseItem.id)):
            if file_id not in linked:
                session.add(ReferenceImage(camera_id=camera.id, file_id=file_id,
                                           source_path=path))
                linked.add(file_id)
        return len(linked)
