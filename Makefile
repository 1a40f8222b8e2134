# Quick start: `make demo` and `make test`. Each sets up what it needs:
# the Debian packages povray, libosmesa6, libllvm19 (Mitsuba's fast variant)
# and chromium (when missing) and a
# virtual environment in .venv with this package installed in editable mode.
# `make docs` builds the documentation site into docs/_build/html.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow test-all docs setup sysdeps bench clean

setup: sysdeps $(STAMP)

# Install the Debian packages that are missing (root or sudo needed once).
sysdeps:
	@need=""; \
	command -v povray >/dev/null 2>&1 || need="$$need povray"; \
	( ldconfig -p 2>/dev/null | grep -q 'libOSMesa\.so' ) || need="$$need libosmesa6"; \
	command -v chromium >/dev/null 2>&1 || need="$$need chromium"; \
	( ldconfig -p 2>/dev/null | grep -q 'libLLVM\.so\.19' ) || need="$$need libllvm19"; \
	if [ -n "$$need" ]; then \
	  echo "Installing Debian packages:$$need"; \
	  SUDO=""; [ "$$(id -u)" -eq 0 ] || SUDO="sudo"; \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$need >/dev/null && \
	  echo "Installed:$$need"; \
	fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,docs,distributed,mitsuba]'
	$(BIN)/falling-water warmup
	touch $(STAMP)

demo: setup
	$(BIN)/python gallery/demo.py

# the suite (under 6 minutes on 2 cores); test-slow: the longer runs marked slow (tanks at rest
# but one, Dask, movies but one, kills, ...: pyproject.toml's markers); test-all: both
test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

test-all: setup
	$(BIN)/python -m pytest -q -m ""

# the site with every gallery script run at its --quick size (tiny runs); the test suite
# builds it without running them (tests/test_docs.py)
docs: setup
	$(BIN)/python -m sphinx -q -b html docs docs/_build/html
	@echo "docs/_build/html/index.html"

bench: setup
	for f in benchmarks/*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf gallery/out runs docs/_build docs/auto_examples docs/api/generated docs/sg_execution_times.rst
