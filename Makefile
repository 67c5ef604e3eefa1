# sbtwr: `make demo` and `make test` work on a fresh machine; both create .venv on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell sha256sum pyproject.toml | cut -c1-12)
# pytest-xdist workers: one a core, at most 4 (each needs ~1 GB); the slowest 10 tests listed.
JOBS   ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)
PYTEST := $(PY) -m pytest -n $(JOBS) --dist loadgroup --durations=10

.PHONY: help venv derive derive-if-stale demo test test-quick lint bench clean

help:
	@echo "make demo    derive if stale, run the paper's scenarios, write results/ (plots, metrics)"
	@echo "make test    the whole test suite (installs the C tools first if it may: .ci/system-packages)"
	@echo "make test-quick  without the slow tests, the derivation's and the cross/emulator ones (listed at the end)"
	@echo "make derive  regenerate generated/ (equations, audit, CasADi and C code)"
	@echo "make bench   benchmarks -> BENCHMARKS.md"
	@echo "make lint    ruff"

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	rm -f $(VENV)/.installed-*
	touch $@

venv: $(STAMP)

derive: $(STAMP)
	$(PY) -m derive

derive-if-stale: $(STAMP)
	$(PY) -m derive --if-stale

demo: derive-if-stale
	$(VENV)/bin/sbtwr demo --out results

test: $(STAMP)
	@.ci/system-packages
	$(PYTEST)

test-quick: $(STAMP)
	$(PYTEST) --quick

lint: $(STAMP)
	$(PY) -m ruff check derive runtime tests bench

bench: derive-if-stale
	$(PY) -m bench

clean:
	rm -rf results build .pytest_cache
