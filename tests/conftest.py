"""Shared fixtures. One headless GL context per test session (moderngl's own
tests do the same); GL errors are checked around every test that uses it.
Parser tests need no context at all."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """tests/data: real third-party files (see tests/data/PROVENANCE.md)."""
    return DATA


@pytest.fixture(scope="session")
def _gl_context():
    from engine.gpu.context import create_headless

    ctx = create_headless()
    yield ctx
    ctx.release()


@pytest.fixture
def ctx(_gl_context):
    """The session's headless GL 4.3 context; fails the test on a pending GL error."""
    assert _gl_context.error == "GL_NO_ERROR", "GL error left by an earlier test"
    yield _gl_context
    err = _gl_context.error
    assert err == "GL_NO_ERROR", f"GL error after test: {err}"
