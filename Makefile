# FleetSight: two commands on a fresh machine.
#   make demo   create .venv if missing, install the pinned dependencies, run `fleetsight demo`
#   make test   the same install, then `make lint` and the whole test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
PIP_VERSION = 26.3
TRACKEVAL_VERSION = 1.3.0
STAMP = $(VENV)/.installed

.PHONY: demo test lint install browser peers schema clean

demo: install
	$(VENV)/bin/fleetsight demo

test: install browser lint
	$(VENV)/bin/python -m pytest

# ruff (style), import-linter (the import contracts in pyproject.toml) and mypy; see tools/lint.py.
lint: install
	$(VENV)/bin/python tools/lint.py

# The dashboard tests drive Debian's Chromium through Playwright (no browser download).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

install: $(STAMP)

$(STAMP): pyproject.toml setup.py clients/python/pyproject.toml clients/coppeliasim/pyproject.toml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet pip==$(PIP_VERSION)
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	# The clients: the Python SDK, then the CoppeliaSim bridge that uses it (clients/*/README.md).
	$(VENV)/bin/python -m pip install --quiet -e ./clients/python
	$(VENV)/bin/python -m pip install --quiet -e ./clients/coppeliasim
	# TrackEval declares opencv-python, which would replace opencv-python-headless's cv2; its
	# real needs are pinned in pyproject.toml, so it goes in without its declared dependencies.
	$(VENV)/bin/python -m pip install --quiet --no-deps trackeval==$(TRACKEVAL_VERSION)
	@touch $@

# Optional: the peer trackers `fleetsight eval tracking --tracker sort|bytetrack|ocsort|sv-bytetrack`
# runs beside ours. `trackers` declares opencv-python (it would replace the headless cv2) and the
# supervision that dropped ByteTrack, so both go in without their declared dependencies.
peers: install
	$(VENV)/bin/python -m pip install --quiet --no-deps trackers==2.6.1 supervision==0.30.9 pydeprecate==0.13.0
	$(VENV)/bin/python -m pip install --quiet requests==2.34.2 defusedxml==0.7.1 rich==15.0.0

schema: install
	$(VENV)/bin/fleetsight schema

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache
