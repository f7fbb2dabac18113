"""Shared test fixtures: the real IWR6843 files in ``../shared/fixtures`` beside the checkout."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("RADAREYE_FIXTURES", REPO.parent / "shared" / "fixtures"))


def free_udp_port(ip: str = "127.0.0.1") -> int:
    """A UDP port on the loopback address ``ip`` that was free a moment ago (for emulator tests)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ip, 0))
    port = s.getsockname()[1]
    s.close()
    return port


def fixture_path(relative: str) -> Path:
    """Path of a real fixture file; skips the test with a message naming the file when it is missing."""
    p = FIXTURES / relative
    if not p.exists():
        pytest.skip(f"fixture file not found: {p} (expected ../shared/fixtures beside the checkout)")
    return p


@pytest.fixture
def fixtures_dir() -> Path:
    if not FIXTURES.exists():
        pytest.skip(f"fixtures folder not found: {FIXTURES}")
    return FIXTURES
