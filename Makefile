# FleetSight: two commands on a fresh machine.
#   make demo   create .venv if missing, install the pinned dependencies, run `fleetsight demo`
#   make test   the same install, then the whole test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
PIP_VERSION = 26.3
TRACKEVAL_VERSION = 1.3.0
STAMP = $(VENV)/.installed

.PHONY: demo test install browser schema clean

demo: install
	$(VENV)/bin/fleetsight demo

test: install browser
	$(VENV)/bin/python -m pytest

# The dashboard tests drive Debian's Chromium through Playwright (no browser download).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

install: $(STAMP)

$(STAMP): pyproject.toml setup.py
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet pip==$(PIP_VERSION)
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	# TrackEval declares opencv-python, which would replace opencv-python-headless's cv2; its
	# real needs are pinned in pyproject.toml, so it goes in without its declared dependencies.
	$(VENV)/bin/python -m pip install --quiet --no-deps trackeval==$(TRACKEVAL_VERSION)
	@touch $@

schema: install
	$(VENV)/bin/fleetsight schema

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache
