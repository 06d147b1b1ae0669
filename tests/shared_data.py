"""Where the tests find the wider real-photo collection ``../shared`` (optional).

A clone of lensprint has no ``../shared`` beside it; every test that reads it
skips with a reason then. Setting ``LENSPRINT_TESTS_WITHOUT_SHARED=1`` hides it
even where it exists, so CI can prove that the rest of the suite does not need
it (``.ci/run`` runs those tests once more that way, from a copy of the checkout
placed where no ``../shared`` exists).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_HIDE = "LENSPRINT_TESTS_WITHOUT_SHARED"
_LOCATION = (Path(__file__).resolve().parents[1] / ".." / "shared").resolve()
SHARED = None if os.environ.get(_HIDE) else _LOCATION
"""The shared folder, or None when it is hidden on purpose."""


def shared_path(*parts: str) -> Path:
    """``../shared/<parts>`` (which may not exist; see :func:`needs_shared`)."""
    return (SHARED if SHARED is not None else _LOCATION / f"<hidden by {_HIDE}>").joinpath(*parts)


def has_shared(*parts: str) -> bool:
    """Whether ``../shared/<parts>`` exists and is not hidden."""
    return SHARED is not None and shared_path(*parts).exists()


def needs_shared(*parts: str) -> pytest.MarkDecorator:
    """Skip the test unless ``../shared/<parts>`` exists (with the reason why)."""
    where = "/".join(parts) or "."
    reason = (f"../shared is hidden ({_HIDE} is set)" if SHARED is None
              else f"../shared/{where} not found: the wider real-photo collection is optional")
    return pytest.mark.skipif(not has_shared(*parts), reason=reason)


def require_shared(*parts: str) -> Path:
    """``../shared/<parts>``, or skip the calling test with the reason it is absent."""
    if not has_shared(*parts):
        pytest.skip(f"../shared/{'/'.join(parts)} not available "
                    f"({'hidden by ' + _HIDE if SHARED is None else 'not found'})")
    return shared_path(*parts)
