# mfemcontact: `make test` and `make demo` work on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
# numba and MKL use all cores unless NUMBA_NUM_THREADS / MKL_NUM_THREADS say otherwise.
export MPLBACKEND ?= Agg

.PHONY: install test test-slow demo bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,viz,mpi]'
	$(PY) -m mfemcontact.warmup
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow" tests

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow tests

demo: $(STAMP)
	$(PY) drivers/demo.py --out results/demo

bench: $(STAMP)
	$(PY) bench/assembly.py --quick

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
