"""Shared fixtures: a per-session compile cache so tests never touch the user's cache."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compile_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    if "HGDCTL_CACHE" not in os.environ:
        os.environ["HGDCTL_CACHE"] = str(tmp_path_factory.mktemp("hgdctl-cache"))
