# Two commands for a fresh machine: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
DATA ?= ../shared/data

.PHONY: demo test lint venv clean extension release test-blender-legs test-bpy42 test-bpy53 test-blender-app

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(PY) scripts/demo.py --data $(DATA)

# The whole suite on bpy 5.0.1, then the Blender tests on the other supported Blender versions.
test: venv lint
	@mkdir -p out
	$(PY) -m pytest -q tests; status=$$?; echo $$status > out/pytest-status; exit $$status
	$(MAKE) --no-print-directory test-blender-legs

# pyflakes' checks (undefined names, unused imports, ...) over the whole tree: a name used before it is
# assigned on some path is a crash waiting for the input that takes that path.
lint: venv
	@mkdir -p out
	$(PY) -m ruff check --quiet --no-cache --select F --output-format concise .; status=$$?; echo $$status > out/lint-status; exit $$status

# Blender tests on bpy 4.2 LTS (Python 3.11) and bpy 5.3 (Python 3.13; skipped with a message where
# no python3.13 exists or bpy 5.3 is not on the package index). Each leg makes its venv on first use.
BLENDER_TESTS := tests/blender tests/blender_install
PYTHON313 ?=
test-blender-legs: test-bpy42 test-bpy53 test-blender-app

test-bpy42: venv
	$(PY) scripts/blender_leg.py --name "bpy 4.2" --python-version 3.11 --python $(PYTHON) \
		--requirements requirements-bpy42.txt --venv .venv-bpy42 -- -q $(BLENDER_TESTS)

test-bpy53: venv
	$(PY) scripts/blender_leg.py --name "bpy 5.3" --python-version 3.13 $(if $(PYTHON313),--python $(PYTHON313)) \
		--optional --requirements requirements-bpy53.txt --venv .venv-bpy53 -- -q $(BLENDER_TESTS)

# tests/blender_app on the real Blender application: Blender >= 4.2 from $BLENDER or PATH, else Debian's
# package (Debian 13, root), else a Debian 13 chroot cached in /var/cache/mocap-gapfill (older Debian,
# root; about 4 minutes and 1.4 GB the first time); skipped with a message anywhere else.
test-blender-app: venv
	$(PY) scripts/blender_app_leg.py

# Per-platform extension zips in dist/ (downloads the scipy wheels into wheels/).
extension: venv
	$(PY) scripts/build_extension.py

# The release in dist/: the four extension zips, the wheel and source archive, SHA256SUMS; each zip
# checked by Blender's validator and installed into bpy and Debian's Blender application
# (scripts/release.py; the application check is skipped with the reason where no Blender >= 4.2 can be had).
release: venv
	$(PY) scripts/release.py

clean:
	rm -rf $(VENV) .venv-bpy42 .venv-bpy53 out dist wheels
