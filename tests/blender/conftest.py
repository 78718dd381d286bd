"""Headless Blender (pip's bpy 5.0.1) with HybridCap enabled from a local extension repo.

BLENDER_USER_RESOURCES must point at a throw-away folder before bpy is first
imported, so tests never touch a real user's Blender configuration.
"""
import os
import tempfile
from pathlib import Path

import pytest

USER_DIR = Path(tempfile.mkdtemp(prefix="hybridcap-blender-user-"))
os.environ["BLENDER_USER_RESOURCES"] = str(USER_DIR)

import bpy  # noqa: E402

from hybridcap_addon import headless as blender_session  # noqa: E402

REPO = blender_session.REPO
ADDON_MODULE = blender_session.ADDON_MODULE


@pytest.fixture(scope="session")
def extension():
    """The working tree enabled as extension `bl_ext.hybridcap_dev.hybridcap`."""
    import addon_utils
    blender_session.enable_extension()
    yield ADDON_MODULE
    addon_utils.disable(ADDON_MODULE, default_set=True, handle_error=blender_session._raise)


@pytest.fixture
def empty_scene():
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene
