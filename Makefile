# Quickstart: `make run` (the main job on built-in defaults) and `make test` (the whole suite).
# Both create .venv on first use and reinstall only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
TORCH := torch==2.13.0$(if $(filter Linux,$(shell uname -s)),+cpu,)

.PHONY: run test install clean

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	# The CPU torch wheel first, so nothing below can resolve torch to a CUDA build: one that pip
	# finds already (a local wheel or index; its miss is not an error, hence 2>/dev/null), else
	# PyTorch's CPU index. PyPI's Linux torch wheel pulls the CUDA libraries, so on Linux the
	# "+cpu" build is named, never a bare version (macOS wheels are CPU builds without the tag).
	$(VENV)/bin/python -m pip install --quiet $(TORCH) 2>/dev/null || \
		$(VENV)/bin/python -m pip install --quiet $(TORCH) --index-url https://download.pytorch.org/whl/cpu
	$(VENV)/bin/python -m pip install --quiet -e ".[test]"
	$(VENV)/bin/python -m pip install --quiet --no-deps pyrvo==0.4.3
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/conav simulate

test: $(STAMP)
	$(VENV)/bin/python -m pytest

clean:
	rm -rf $(VENV) out
