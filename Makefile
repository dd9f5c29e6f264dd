# pinsts: `make demo` and `make test` do everything on a fresh machine with Python 3.11.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the solver's matrices are small: BLAS threads only add contention
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: demo test test-all mutate bench urdf clean

# the compiled core needs a C++ compiler (installed here if missing, as chromium for the tests); it is built
# against the venv's own pin wheel (no build isolation), its translation units side by side, in about 1.7 minutes
$(STAMP): pyproject.toml setup.py pinsts/_core.cpp pinsts/_rollout.cpp pinsts/_problem.cpp pinsts/_chain.cpp pinsts/_core.hpp pinsts/_kernels.cpp pinsts/_recursion.hpp pinsts/_dense_recursion.hpp
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	command -v g++ >/dev/null || (apt-get update -qq && apt-get install -y -qq g++) || echo "no C++ compiler: pinsts will run on its Python path"
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet 'setuptools>=68' wheel 'pin==4.1.0' 'cmeel-eigen==3.4.1' 'numpy>=1.26'
	$(BIN)/python -m pip install --quiet --no-build-isolation -e '.[dev,cluster,refine]'
	touch $(STAMP)

# a 75 kg, 1.75 m person with a weak knee (R = 10, 300, 30), planned with warm start + imitation (the shipped
# Experiment 2 demonstrations), then its curves and the replay page
demo: $(STAMP)
	mkdir -p out
	$(BIN)/pinsts solve --mass 75 --height 1.75 --weights 10,300,30 --method combined --output out/solution.npz
	$(BIN)/pinsts plot out/solution.npz --output out/curves.png
	$(BIN)/pinsts replay out/solution.npz --html out/replay.html
	@echo "open out/replay.html in a browser, or run: $(BIN)/pinsts replay out/solution.npz"

test: $(STAMP)
	command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ""

# mutation testing (hours for the whole of pinsts/ here; not part of `make test`): one worker, low
# priority. MUTATE selects functions by mutmut's mutant-name globs, e.g. MUTATE='pinsts.library.*';
# SAMPLE=N runs a seeded sample of N mutants per module instead of all (tools/mutation_score.py)
MUTATE ?= pinsts.dynamics.* pinsts.ilqr.* pinsts.demonstration.* pinsts.nearest.* pinsts.library.* pinsts.experiments.*
GLOBS = $(foreach m,$(MUTATE),'$(m)')
mutate: $(STAMP)
	nice -n 15 $(BIN)/mutmut run --max-children 1 $(if $(SAMPLE),$$($(BIN)/python tools/mutation_score.py --names $(SAMPLE) $(GLOBS)),$(GLOBS))
	$(BIN)/python tools/mutation_score.py $(if $(SAMPLE),--sample $(SAMPLE)) $(GLOBS)

bench: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/bench_dynamics.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/bench_ilqr.py

urdf: $(STAMP)
	$(BIN)/python -m pinsts.reference_models

clean:
	rm -rf $(VENV) out build *.egg-info mutants
