# Everything runs inside a virtual environment that this Makefile creates and fills.
# On a fresh machine `make test` and `make design TARGET=fig5a` are the whole set-up.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

TARGET ?= fig5a
SYSTEM ?= network/examples/fig3c.toml
DESIGN ?= results/fig5a
OUT    ?=
PRESET ?= library
THICKNESSES ?=
COUNT  ?=
WORKERS ?=
THREADS ?=
FIGURES ?=
SCHEDULER ?=
MAX_DV ?=
MAX_INC ?=
REYNOLDS_LIMIT ?=
TAU_WEIGHT ?=
LIBRARY ?= library/actuators.h5
# Pass a library to the design/simulate stages only when LIBRARY is given explicitly.
LIBRARY_ARG = $(if $(filter command line environment,$(origin LIBRARY)),--library $(LIBRARY))

.DEFAULT_GOAL := help
.PHONY: help venv test test-slow meshes library library-report design simulate sensitivity \
        bench-fe bench-assembly bench-library bench-network bench-design bench-design-scaling clean

help:  ## List the targets
	@grep -E '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | \
	  awk 'BEGIN {FS = ":.*## "}; {printf "  %-16s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null || \
	  { echo "make: $(PYTHON) is missing or older than Python 3.11; give one, e.g. make PYTHON=python3.11 ..." >&2; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[all]'
	touch $(STAMP)

venv: $(STAMP)  ## Create the virtual environment and install the package

test: $(STAMP)  ## Run the default (fast, coarse-mesh) test suite
	$(PY) -m pytest -q

test-slow: $(STAMP)  ## Run the slow verification tests (mesh convergence, fine meshes)
	$(PY) -m pytest -q -m slow

meshes: $(STAMP)  ## Regenerate the committed coarse meshes in meshes/
	$(PY) -m actuator_fe meshes --out meshes

# The settings that change what `make library` builds (the others only change how).
LIBRARY_CHANGES = $(strip $(if $(filter-out library,$(PRESET)),PRESET) $(if $(THICKNESSES),THICKNESSES) \
  $(if $(COUNT),COUNT) $(if $(MAX_DV),MAX_DV) $(if $(MAX_INC),MAX_INC) $(if $(GENT_STOP),GENT_STOP) $(if $(RESCUE_GENT),RESCUE_GENT) \
  $(if $(INERTIA),INERTIA) $(if $(SNAP),SNAP) $(if $(RETRY),RETRY) $(if $(PRECISION),PRECISION) \
  $(if $(REPRODUCIBLE),REPRODUCIBLE))

library: $(STAMP)  ## Build library/actuators.h5 (LIBRARY) by FE (PRESET, THICKNESSES, COUNT, WORKERS, THREADS, SCHEDULER, FIGURES, MAX_DV, MAX_INC, GENT_STOP, RESCUE_GENT, INERTIA, SNAP, RETRY, PRECISION, REPRODUCIBLE)
	@if [ "$(origin LIBRARY)" = file ] && [ -n "$(LIBRARY_CHANGES)" ]; then \
	  echo "make library: $(LIBRARY_CHANGES) change what is built; give LIBRARY=FILE (the default would overwrite the shipped $(LIBRARY))" >&2; exit 2; fi
	@if [ -z "$(FIGURES)" ] && [ "$(abspath $(dir $(LIBRARY)))" = "$(abspath library)" ] && \
	  [ "$(abspath $(LIBRARY))" != "$(abspath library/actuators.h5)" ]; then \
	  echo "make library: give FIGURES=DIR for $(LIBRARY) (its figures would overwrite the shipped library/figures/)" >&2; exit 2; fi
	$(PY) -m actuator_fe library --mesh $(PRESET) --out $(LIBRARY) \
	  $(if $(THICKNESSES),--thickness $(THICKNESSES)) $(if $(COUNT),--count $(COUNT)) \
	  $(if $(WORKERS),--workers $(WORKERS)) $(if $(THREADS),--threads $(THREADS)) \
	  $(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(if $(FIGURES),--figures $(FIGURES)) \
	  $(if $(MAX_DV),--max-dv $(MAX_DV)) $(if $(MAX_INC),--max-increment $(MAX_INC)) $(if $(GENT_STOP),--gent-stop $(GENT_STOP)) \
	  $(if $(RESCUE_GENT),--rescue-gent-limit $(RESCUE_GENT)) \
	  $(if $(INERTIA),--inertia-correction $(INERTIA)) $(if $(SNAP),--snap-search $(SNAP)) \
	  $(if $(RETRY),--retry-exhausted $(RETRY)) $(if $(PRECISION),--factor-precision $(PRECISION)) $(if $(REPRODUCIBLE),--reproducible $(REPRODUCIBLE))

design: $(STAMP)  ## Inverse design for TARGET (a shipped name or a TOML path) into results/<name>/ (OUT, LIBRARY, REYNOLDS_LIMIT, TAU_WEIGHT)
	$(PY) -m design run $(TARGET) $(if $(OUT),--out $(OUT)) $(LIBRARY_ARG) $(if $(REYNOLDS_LIMIT),--reynolds-limit $(REYNOLDS_LIMIT)) $(if $(TAU_WEIGHT),--tau-weight $(TAU_WEIGHT))

simulate: $(STAMP)  ## Simulate SYSTEM (a system TOML) into OUT (default out/<system name>)
	$(PY) -m network simulate $(SYSTEM) $(if $(OUT),--out $(OUT)) $(LIBRARY_ARG)

sensitivity: $(STAMP)  ## Map Z over input pressure and duration for DESIGN (a results folder)
	$(PY) -m design sensitivity $(DESIGN) $(LIBRARY_ARG)

library-report: $(STAMP)  ## Print the library's tables (ranges, plateaus, leave-one-out, Fig. 3 cases)
	$(PY) -m actuator_fe.library_report $(LIBRARY) --fig3

bench-fe: $(STAMP)  ## Benchmark the FE solver per mesh preset
	$(PY) bench/bench_fe.py

bench-assembly: $(STAMP)  ## One residual and one tangent evaluation against in-process references
	$(PY) bench/bench_assembly.py

bench-library: $(STAMP)  ## Benchmark a library build
	$(PY) bench/bench_library.py

bench-network: $(STAMP)  ## Reference vs batched network integration: speed ratio and accuracy
	$(PY) bench/bench_network.py

bench-design: $(STAMP)  ## Run fig5a and fig5e designs and print the quality table
	$(PY) bench/bench_design.py

bench-design-scaling: $(STAMP)  ## Planted-design recovery on 4 to 40 actuators (chains and parallel chains)
	$(PY) bench/bench_design_scaling.py

clean:  ## Remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache build *.egg-info
