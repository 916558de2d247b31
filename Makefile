# slamedu: `make demo` runs the main job, `make test` runs every test.
# Both create .venv and install everything on first use (torch==2.13.0 first:
# a bare `torch` could pull a multi-GB CUDA build).

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out
export NO_MKDOCS_2_WARNING := 1
# Only the jobs that write figures to files draw headless. JupyterLab and its kernels must
# not inherit MPLBACKEND=Agg: a kernel given Agg shows no figure at all (the kernel picks
# its inline backend itself when the variable is unset). tests/lessons/test_make_lab.py checks it.
demo bench: export MPLBACKEND = Agg

.PHONY: demo test test-fast docs lessons lab lab-env kernel bench browser clean help

help:
	@echo "make demo   - compare every estimator on the seed world, with the seed's model and the matched one (writes $(OUT)/)"
	@echo "make test   - run the whole test suite (lessons, site and browser check included)"
	@echo "make docs   - build the site offline into site/ (mkdocs build --strict)"
	@echo "make lessons - regenerate lessons/*.ipynb from the .py files (keeps your outputs)"
	@echo "make lab    - open the lessons in JupyterLab (installs it into .venv once)"
	@echo "make bench  - the scaling benchmark (slamedu bench)"
	@echo "make kernel - register the kernel \"Python 3 (slamedu)\" for your own Jupyter (done by the first make)"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev,docs]'
	$(PY) -m ipykernel install --sys-prefix --name python3 > /dev/null
	$(MAKE) --no-print-directory kernel > /dev/null
	touch $@

# The kernel for a Jupyter outside .venv: installed per user, where every Jupyter looks,
# and started with the venv's python by its absolute path.
kernel:
	$(abspath $(PY)) -m ipykernel install --user --name slamedu --display-name "Python 3 (slamedu)"

# The browser check of the site needs Debian's chromium.
browser:
	@command -v chromium > /dev/null || (apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium > /dev/null)

demo: $(STAMP)
	$(VENV)/bin/slamedu simulate --scenario seed --out $(OUT)/seed_world.npz --plot $(OUT)/seed_world.png
	$(VENV)/bin/slamedu compare --scenario seed --out $(OUT)/seed_model
	$(VENV)/bin/slamedu compare --scenario seed --matched --out $(OUT)/matched_model

# Two workers, one BLAS thread each (the machine's two cores); tests of one module stay on one worker.
test: $(STAMP) browser
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n 2 --dist loadscope

test-fast: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n 2 --dist loadscope -m "not slow"

docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict

lessons: $(STAMP)
	$(VENV)/bin/jupytext --sync lessons/*.py

lab: $(STAMP)
	@$(PY) -c "import jupyterlab, ipywidgets" 2> /dev/null || $(PY) -m pip install --quiet -e '.[lab]'
	$(VENV)/bin/jupyter lab lessons/

# The environment `make lab` gives JupyterLab and so its kernels (no target-specific variables
# on either target): tests/lessons/test_make_lab.py executes a lesson in it and counts the figures.
lab-env:
	@env

bench: $(STAMP)
	$(VENV)/bin/slamedu bench --out $(OUT)/bench

clean:
	rm -rf site $(OUT) .pytest_cache .cache
