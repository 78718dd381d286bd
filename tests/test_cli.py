"""core.cli: the hybridcap command."""
import subprocess
import sys
import tomllib
from pathlib import Path

import core
from core import cli

REPO = Path(__file__).resolve().parents[1]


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


def test_capture_smoothing_is_parsed_and_a_negative_one_is_refused(capsys):
    parser = cli.build_parser()
    assert parser.parse_args(["capture", "take", "-o", "m.npz", "--smooth", "0"]).smooth == 0.0
    assert parser.parse_args(["capture", "take", "-o", "m.npz"]).smooth is None
    try:
        parser.parse_args(["capture", "take", "-o", "m.npz", "--smooth", "-0.1"])
    except SystemExit as stop:
        assert stop.code == 2
    else:
        raise AssertionError("a negative --smooth was accepted")
    assert "'-0.1': give 0 or more seconds" in capsys.readouterr().err
