# Two commands do all the set-up on a fresh Debian 12 / Python 3.11 machine:
#   make demo   render a built-in scene, fit it, render held-out views and an orbit GIF
#   make test   run the test suite (what .ci/run calls)
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test setup

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh $(PYTHON) $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/radiance demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest tests
