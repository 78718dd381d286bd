import re
import subprocess
import sys
import tomllib
from pathlib import Path

import core
from core import cli

REPO = Path(__file__).resolve().parents[1]


def test_core_imports_without_bpy_or_torch():
    code = (
        "import pkgutil, importlib, sys, core\n"
        "mods = [m.name for m in pkgutil.walk_packages(core.__path__, 'core.') if not m.name.endswith('__main__')]\n"
        "[importlib.import_module(m) for m in mods]\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('bpy', 'torch', 'mathutils', 'bl_ext'))\n"
        "assert not bad, bad\n"
        "print(len(mods))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) >= 10


def test_core_uses_relative_imports_only():
    # Inside Blender core is a subpackage (bl_ext.<repo>.hybridcap.core): absolute imports would break.
    for path in (REPO / "core").rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*(from core[ .]|import core\b)", text, re.M), path
        assert not re.search(r"^\s*(import|from) (bpy|torch|mathutils)\b", text, re.M), path


def test_versions_agree():
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert manifest["version"] == project["project"]["version"] == core.__version__
    assert manifest["id"] == "hybridcap" and manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert manifest["blender_version_min"] == "5.0.0"


def test_cli_info(capsys):
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "upper_arm 0.2" in out and "blazepose33: 33 keypoints" in out and "body25: 25 keypoints" in out


def test_console_script_installed():
    exe = Path(sys.executable).with_name("hybridcap")
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and core.__version__ in out.stdout
