"""The version of Mocap Gap Fill. Its one source is ``blender_manifest.toml``.

In a checkout (and in the Blender extension) the manifest sits beside ``core/`` and is read here;
an installed package (``mocap_gapfill``) has no manifest beside it and reports the version of its
distribution's metadata, which the build took from the manifest (``setup.py``).
"""
from __future__ import annotations

from pathlib import Path

DISTRIBUTION = "mocap-gapfill"
MANIFEST = Path(__file__).resolve().parent.parent / "blender_manifest.toml"


def version() -> str:
    """The version string, e.g. ``"0.2.0"``."""
    # Imported here: every command's start builds the parser, and importlib.metadata alone costs
    # about as much as reading a small C3D file.
    import tomllib
    from importlib import metadata

    if __name__.split(".")[0] != "mocap_gapfill" and MANIFEST.is_file():
        with MANIFEST.open("rb") as file:
            return str(tomllib.load(file)["version"])
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"
