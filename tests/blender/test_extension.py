"""The extension as Blender sees it: registration, manifest validation, the built zip."""
import zipfile
from pathlib import Path

import pytest

import bpy
from conftest import ADDON_MODULE, REPO

OPERATORS = ("add_template", "rig_template", "import_take", "detect_keypoints", "import_openpose", "import_imu",
             "set_pose_frame", "calibrate", "capture", "bake", "preview", "render_overlay")
PANELS = ("template", "take", "calibrate", "capture", "bake", "preview")
OUR_TYPES = tuple(f"HYBRIDCAP_OT_{o}" for o in OPERATORS) + tuple(f"HYBRIDCAP_PT_{p}" for p in PANELS)



def _registered():
    return [name for name in OUR_TYPES if hasattr(bpy.types, name)]


def _raise(exc):
    raise exc


@pytest.mark.blender
def test_register_unregister_register(extension, capfd):
    import addon_utils
    assert _registered() == list(OUR_TYPES) and hasattr(bpy.types.Scene, "hybridcap")
    addon_utils.disable(ADDON_MODULE, default_set=True, handle_error=_raise)
    assert _registered() == [] and not hasattr(bpy.types.Scene, "hybridcap")
    assert not hasattr(bpy.ops.hybridcap, "add_template") or "add_template" not in dir(bpy.ops.hybridcap)
    # Enabling again registers the `blender -c hybridcap` command again: Blender warns
    # "registered duplicate command" if disabling left the first one behind.
    capfd.readouterr()
    addon_utils.enable(ADDON_MODULE, default_set=True, handle_error=_raise)
    assert _registered() == list(OUR_TYPES)
    assert "duplicate command" not in capfd.readouterr().err
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.hybridcap.add_template() == {"FINISHED"}


def _cli(args):
    from bl_pkg import bl_extension_cli
    return bl_extension_cli.cli_extension_handler(args)


@pytest.mark.blender
def test_blender_validates_manifest(capsys):
    assert _cli(["validate", str(REPO)]) in (0, None)
    out = capsys.readouterr().out
    assert "error" not in out.lower(), out


@pytest.mark.blender
def test_blender_validator_rejects_bad_manifest(tmp_path, capsys):
    # The validator is real: a tagline with trailing punctuation must fail.
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "__init__.py").write_text("def register(): pass\ndef unregister(): pass\n")
    text = (REPO / "blender_manifest.toml").read_text()
    tagline = next(line for line in text.splitlines() if line.startswith("tagline"))
    (bad / "blender_manifest.toml").write_text(text.replace(tagline, 'tagline = "Ends with a full stop."'))
    result = _cli(["validate", str(bad)])
    assert result not in (0, None)
    assert "tagline" in capsys.readouterr().out.lower()


@pytest.mark.blender
def test_build_zip_leaves_out_development_files(tmp_path):
    assert _cli(["build", "--source-dir", str(REPO), "--output-dir", str(tmp_path)]) in (0, None)
    zips = list(tmp_path.glob("hybridcap-*.zip"))
    assert len(zips) == 1, list(tmp_path.iterdir())
    names = zipfile.ZipFile(zips[0]).namelist()
    for required in ("blender_manifest.toml", "__init__.py", "LICENSE", "core/template.py",
                     "core/data/template_smpl24.npz", "core/data/NOTICE.md", "hybridcap_addon/__init__.py"):
        assert required in names, required
    for excluded in ("training/", "tests/", ".ci/", "tools/", "benchmarks/", ".venv/", "requirements/", "samples/", "takes/",
                     "__pycache__/", ".git/"):
        assert not any(n.startswith(excluded) or f"/{excluded}" in n for n in names), excluded
    # The code, the template and the network ensemble (5.9 MB of weights, two members) come to
    # about 6.5 MB; a dataset, take or checkpoint swept in would pass the limit by far.
    assert Path(zips[0]).stat().st_size < 8_000_000


INSTALLED_CHECK = r"""
import sys
import bpy
import addon_utils
from bl_pkg import bl_extension_cli
rc = bl_extension_cli.cli_extension_handler(["install-file", "-r", "user_default", "-e", sys.argv[1]])
print("install rc", rc)
addon_utils.enable("bl_ext.user_default.hybridcap", default_set=True)
import bl_ext.user_default.hybridcap as ext
print("from", ext.__file__)
bpy.ops.wm.read_homefile(use_empty=True)
print("add_template", bpy.ops.hybridcap.add_template())
rig = bpy.context.active_object
print("bones", len(rig.data.bones))
import importlib
batch = importlib.import_module("bl_ext.user_default.hybridcap.hybridcap_addon.batch")
print("batch rc", batch.main(["capture", sys.argv[2], "--out", sys.argv[2] + "/x.blend"]))
"""


@pytest.mark.blender
def test_built_zip_installs_into_a_clean_user_directory_and_runs(tmp_path):
    import os
    import subprocess
    import sys
    assert _cli(["build", "--source-dir", str(REPO), "--output-dir", str(tmp_path)]) in (0, None)
    zip_path = next(tmp_path.glob("hybridcap-*.zip"))
    user = tmp_path / "clean_user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    r = subprocess.run([sys.executable, "-c", INSTALLED_CHECK, str(zip_path), str(tmp_path)], env=env,
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    out = r.stdout
    assert r.returncode == 0, r.stderr[-3000:]
    assert "install rc 0" in out or "install rc None" in out, out
    assert str(user / "extensions" / "user_default" / "hybridcap") in out     # not the working tree
    assert "add_template {'FINISHED'}" in out and "bones 24" in out
    assert "batch rc 1" in out and "no take.json" in r.stderr


def _fake_wheel(folder, name):
    """A tiny stand-in wheel (a zip named by the wheel convention) for testing the packaging."""
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(folder / name, "w") as z:
        z.writestr(name.split("-")[0] + "/__init__.py", "")


@pytest.mark.blender
def test_release_build_puts_each_platforms_wheels_in_its_zip_and_checks_them(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "tools" / "build_extension.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    wheels = tmp_path / "wheels"
    for plat, tag in (("linux-x64", "manylinux_2_17_x86_64"), ("windows-x64", "win_amd64")):
        _fake_wheel(wheels / plat, "purepkg-1.0-py3-none-any.whl")
        _fake_wheel(wheels / plat, f"natpkg-1.0-cp311-cp311-{tag}.whl")
    zips = tool.build_release(tmp_path / "dist", ["linux-x64", "windows-x64"], wheels)
    assert [z.name for z in zips] == ["hybridcap-0.1.0-linux_x64.zip", "hybridcap-0.1.0-windows_x64.zip"]
    linux = [n for n in zipfile.ZipFile(zips[0]).namelist() if n.endswith(".whl")]
    assert sorted(Path(n).name for n in linux) == ["natpkg-1.0-cp311-cp311-manylinux_2_17_x86_64.whl",
                                                   "purepkg-1.0-py3-none-any.whl"]
    # A platform without one of the packages is caught, not shipped broken.
    (wheels / "windows-x64" / "natpkg-1.0-cp311-cp311-win_amd64.whl").unlink()
    with pytest.raises(SystemExit, match="windows_x64.zip lacks wheels for natpkg"):
        tool.build_release(tmp_path / "dist2", ["linux-x64", "windows-x64"], wheels)
    assert tool.requirements()[1] == ["mediapipe==0.10.21"]
    assert not any(r.startswith("numpy") for r in tool.requirements()[0])
