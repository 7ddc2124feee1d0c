"""The version has one source, the Cargo workspace; everything that reports it must agree."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import mares_ea

ROOT = Path(__file__).resolve().parent.parent


def cargo_version() -> str:
    with open(ROOT / "Cargo.toml", "rb") as f:
        return tomllib.load(f)["workspace"]["package"]["version"]


def test_the_version_is_a_plain_release_number():
    # Cargo's "0.2.0-rc.1" and the wheel's PEP 440 "0.2.0rc1" are spelled differently, so the
    # equalities below hold only for X.Y.Z: a pre-release would have to revisit them.
    assert re.fullmatch(r"\d+\.\d+\.\d+", cargo_version())


def test_pyproject_takes_the_version_from_cargo():
    with open(ROOT / "pyproject.toml", "rb") as f:
        project = tomllib.load(f)["project"]
    assert "version" not in project
    assert "version" in project["dynamic"]


def test_package_metadata_and_extension_report_the_cargo_version():
    assert mares_ea.__version__ == cargo_version()
    assert importlib.metadata.version("mares-ea") == cargo_version()


def test_command_line_reports_the_cargo_version():
    out = subprocess.run(
        [sys.executable, "-m", "mares_ea", "--version"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.split() == ["mares-ea", cargo_version()]


def test_the_newest_changelog_entry_is_the_cargo_version():
    headings = re.findall(r"^## \[([^\]]+)\]", (ROOT / "CHANGELOG.md").read_text(), re.M)
    releases = [h for h in headings if h != "Unreleased"]
    assert releases, "CHANGELOG.md has no version heading"
    assert releases[0] == cargo_version()
