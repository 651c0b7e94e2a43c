"""The demo world, made once per test process (rendering and perception take seconds)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def world():
    from mirrorsim.faces.world import demo_world

    return demo_world(0, particles=200)


@pytest.fixture(scope="session")
def app(world):
    from mirrorsim.faces.server import create_app

    return create_app(world)
