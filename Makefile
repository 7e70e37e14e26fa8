# imac: every target sets up .venv/ by itself on a fresh machine (Python >= 3.11, pip, PyPI).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all setup test demo bench lint clean browser

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP) browser
	$(BIN)/python -m pytest -n 2 -q

# the viewer's browser tests drive Debian's chromium (never a downloaded browser): installed
# with apt-get when missing and run as root (CI); otherwise those tests skip and say why
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  else echo "make: /usr/bin/chromium is missing and this is not root: the browser tests will skip"; fi; \
	fi

demo: $(STAMP)
	$(BIN)/imac demo -o demo_output

bench: $(STAMP) browser
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/fleet.py
	$(BIN)/python benchmarks/viewer_load.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) demo_output .pytest_cache
