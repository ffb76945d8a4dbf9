"""Run the Blender tests on another bpy/Python in its own virtualenv (created on first use).

    python scripts/blender_leg.py --name "bpy 4.2" --python-version 3.11 \
        --requirements requirements-bpy42.txt --venv .venv-bpy42 -- tests/blender tests/blender_install

The venv is rebuilt when the requirements file or the interpreter changes. With --optional the leg
is skipped, with a message saying why, when no interpreter of that version is on the machine or when
the package index has no matching bpy; any other failure fails the leg. The exit status is pytest's.
"""
from __future__ import annotations

import argparse
import glob
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

# pip's words for "that version does not exist (for this Python)"; anything else is a real failure.
NOT_AVAILABLE = ("No matching distribution found", "Could not find a version that satisfies")


def find_python(version: str, explicit: str | None) -> str | None:
    """An interpreter of this major.minor version: the given one, on PATH, or a pyenv/system install."""
    candidates = [explicit] if explicit else [
        f"python{version}",
        *sorted(glob.glob(os.path.expanduser(f"~/.pyenv/versions/{version}*/bin/python{version}")), reverse=True),
        f"/usr/local/bin/python{version}", f"/usr/bin/python{version}",
    ]
    for exe in candidates:
        try:
            out = subprocess.run([exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                                 capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if out.returncode == 0 and out.stdout.strip() == version:
            return shutil.which(exe) or exe
    return None


def ensure_venv(python: str, venv: Path, requirements: Path) -> tuple[bool, str]:
    """(ok, pip output) after making `venv` match `requirements`; reused when already up to date."""
    stamp = venv / ".installed"
    key = hashlib.sha256(requirements.read_bytes() + python.encode()).hexdigest()
    if stamp.is_file() and stamp.read_text().strip() == key:
        return True, ""
    print(f"creating {venv} with {python} from {requirements} ...", flush=True)
    subprocess.run([python, "-m", "venv", "--clear", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check"]
    proc = subprocess.run([*pip, "install", "--quiet", "-r", str(requirements)], capture_output=True, text=True)
    if proc.returncode != 0:
        return False, proc.stdout + proc.stderr
    stamp.write_text(key + "\n")
    return True, ""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", required=True, help="leg name for messages, e.g. 'bpy 4.2'")
    parser.add_argument("--python-version", required=True, help="major.minor, e.g. 3.13")
    parser.add_argument("--python", help="interpreter to use (default: search for one)")
    parser.add_argument("--requirements", type=Path, required=True)
    parser.add_argument("--venv", type=Path, required=True)
    parser.add_argument("--optional", action="store_true",
                        help="skip (exit 0) when the interpreter or the bpy release is unavailable")
    parser.add_argument("pytest_args", nargs="*")
    args = parser.parse_args(argv)
    title = f"Blender test leg {args.name} (Python {args.python_version})"
    print(f"== {title} ==", flush=True)

    python = find_python(args.python_version, args.python)
    if python is None:
        message = f"no python{args.python_version} found on this machine"
        if args.optional:
            print(f"SKIPPED {title}: {message}.")
            return 0
        print(f"FAILED {title}: {message}.", file=sys.stderr)
        return 1

    ok, pip_output = ensure_venv(python, args.venv, args.requirements)
    if not ok:
        lines = [line for line in pip_output.strip().splitlines() if line.strip()]
        if args.optional and any(word in pip_output for word in NOT_AVAILABLE):
            shutil.rmtree(args.venv, ignore_errors=True)     # retried next time: the release may appear
            wanted = next((line.strip() for line in args.requirements.read_text().splitlines()
                           if line.strip().startswith("bpy")), "bpy")
            why = [line.strip() for line in lines if any(word in line for word in NOT_AVAILABLE)]
            print(f"SKIPPED {title}: {args.requirements} ({wanted}) cannot be installed from the package "
                  f"index for Python {args.python_version}. pip said: {' / '.join(why)}")
            return 0
        print(f"FAILED {title}: installing {args.requirements} failed:\n" + "\n".join(lines[-15:]),
              file=sys.stderr)
        return 1

    # Test folders not (yet) in the checkout are named, not passed: pytest would stop on them.
    pytest_args = [a for a in args.pytest_args if a.startswith("-") or Path(a.split("::")[0]).exists()]
    for missing in sorted(set(args.pytest_args) - set(pytest_args)):
        print(f"note: {missing} does not exist, not run in this leg")
    if not any(not a.startswith("-") for a in pytest_args) and any(not a.startswith("-") for a in args.pytest_args):
        print(f"FAILED {title}: none of the test paths exist", file=sys.stderr)
        return 1
    cmd = [str(args.venv / "bin" / "python"), "-m", "pytest", *pytest_args]
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main())
