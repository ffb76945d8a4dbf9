"""The package version from blender_manifest.toml, its one source (everything else is in pyproject.toml)."""
import tomllib
from pathlib import Path

from setuptools import setup

with (Path(__file__).resolve().parent / "blender_manifest.toml").open("rb") as manifest:
    setup(version=tomllib.load(manifest)["version"])
