# The two commands of the README: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
CHROMIUM := /usr/bin/chromium
COMPOSE  := /usr/bin/docker-compose
SUDO     := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: run test bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e .
	@echo "compiling the image kernels once (numba; about a minute on a slow machine)"
	$(BIN)/comets aiip warm-up
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[test]'
	$(BIN)/comets aiip warm-up
	touch $@

# The dashboard's browser test drives Debian's Chromium (Playwright does not download a browser here);
# the deployment test validates docker-compose.yml with Debian's docker-compose (no Docker engine needed).
$(CHROMIUM) $(COMPOSE):
	$(SUDO) apt-get update -qq
	$(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium chromium-driver docker-compose

run: $(STAMP)
	$(BIN)/comets up

test: $(TEST_STAMP) | $(CHROMIUM) $(COMPOSE)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) .comets build *.egg-info
