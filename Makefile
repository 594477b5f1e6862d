# plans-py: `make demo` runs the pipeline end to end on a small config; `make test` runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-rosette test-slow fuzz lint demo reproduce readme-results benchmarks vizdoom-map clean docker

$(STAMP): pyproject.toml scripts/install.sh
	scripts/install.sh $(VENV)
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP) test-rosette
	$(PY) -m pytest -q

# The Racket files' own rackunit tests (module+ test), where Racket and Rosette are installed. They get
# the z3 that the Python side gives the Rosette worker (find_z3: $PLANS_Z3, else the z3-solver wheel's
# beside $(PY), else z3 on PATH) as $PLANS_Z3, which worker.rkt's use-z3! reads; with none of those,
# Rosette's own (<package>/bin/z3, absent after an offline raco pkg install), else a skip line.
RKT_DIR := src/plans_py/rosette
RACO ?= raco
RACKET ?= racket
FIND_Z3 := from plans_py.synth.rosette_backend import find_z3; print(find_z3() or "")
# Rosette's solver path, <package>/rosette/solver/smt/../../../bin/z3, from its main.rkt: simplified as
# text, since main.rkt/.. is no directory to the file system.
ROSETTE_OWN_Z3 := (exit (if (file-exists? (simplify-path (build-path (collection-file-path "main.rkt" "rosette") \
	(quote up) (quote up) "bin" "z3") \#f)) 0 1))
test-rosette:
	@if ! command -v $(RACO) >/dev/null 2>&1; then \
	  echo "test-rosette: skipped, raco (Racket) is not on PATH (apt-get install racket; raco pkg install rosette)"; \
	elif ! $(RACKET) -l racket/base -l rosette -e '(void)' >/dev/null 2>&1; then \
	  echo "test-rosette: skipped, Rosette is not installed for $(RACKET) (raco pkg install rosette)"; \
	else \
	  z3=$$( { [ -x $(PY) ] && $(PY) -c '$(FIND_Z3)'; } || command -v z3 || true); \
	  if [ -n "$$z3" ]; then \
	    echo "test-rosette: z3 $$z3"; PLANS_Z3="$$z3" $(RACO) test $(RKT_DIR); \
	  elif $(RACKET) -l racket/base -e '$(ROSETTE_OWN_Z3)'; then \
	    echo "test-rosette: z3 Rosette's own"; $(RACO) test $(RKT_DIR); \
	  else \
	    echo "test-rosette: skipped, no z3 for Rosette: none from \$$PLANS_Z3, beside $(PY) or on PATH, and Rosette has no bin/z3 (make install; scripts/install-rosette.sh)"; \
	  fi; \
	fi

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# Damaged inputs against every command (tests/fuzz_cli.py): each must end with rc 0 and a valid output or
# one error line, never a traceback, a crash, a hang or more than 2 GB. CASES=2000 by default (~15 min).
CASES ?= 2000
fuzz: $(STAMP)
	$(PY) tests/fuzz_cli.py --cases $(CASES) --workers 2

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

# The main job end to end on a small config (minutes on a CPU), ending with the results table.
demo: $(STAMP)
	$(VENV)/bin/plans reproduce --config configs/karel-quick.toml --out runs/karel-quick

# The paper-scale experiments where torch sees a CUDA GPU (hours to days); without one the paper configs
# cannot run (they are CUDA-only), so Karel on the paper's own split on the CPU instead (karel-full,
# more than an hour). docs/reproduce.md. GPU is asked of torch only when this target runs; `GPU=0` or
# `GPU=1` on the command line overrides it.
GPU ?= $(shell $(PY) -c "import torch; print(int(torch.cuda.is_available()))" 2>/dev/null || echo 0)
PAPER_CONFIGS := karel-paper vizdoom-paper vizdoom-ifelse-paper
REPRODUCE_CONFIGS = $(if $(filter 1,$(GPU)),$(PAPER_CONFIGS),karel-full)
reproduce: $(STAMP)
	@echo "make reproduce: $(if $(filter 1,$(GPU)),CUDA GPU found,no CUDA GPU): running $(REPRODUCE_CONFIGS)"
	set -e; for name in $(REPRODUCE_CONFIGS); do \
	  $(VENV)/bin/plans reproduce --config configs/$$name.toml --out runs/$$name; done

# README's headline table and docs/results/README.md's full block from finished runs' reports, each run
# published to docs/results/NAME first (never typed by hand). The karel-full and -choice,
# karel-oracle, -choice and -choice-rosette, vizdoom-medium and -choice, vizdoom-ifelse-medium and -choice
# runs (over an hour, ~12, ~20, ~50, ~50, ~72, ~30, ~50, ~30 min; the -choice runs with --reuse-from) are
# taken from their published copies unless RUNS names fresh ones.
RUNS ?= runs/karel-quick docs/results/karel-full docs/results/karel-full-choice docs/results/karel-oracle \
	docs/results/karel-oracle-choice docs/results/karel-oracle-choice-rosette \
	docs/results/vizdoom-medium docs/results/vizdoom-medium-choice docs/results/vizdoom-ifelse-medium \
	docs/results/vizdoom-ifelse-medium-choice
readme-results: $(STAMP)
	$(PY) -m plans_py.reproduce.readme README.md $(RUNS)

benchmarks: $(STAMP)
	$(PY) benchmarks/generate.py
	$(PY) benchmarks/solver.py
	$(PY) benchmarks/neural.py

# The ViZDoom room (a WAD written by src/plans_py/envs/vizdoom_map.py, no external tool). It is also
# built automatically on first use, into $$PLANS_CACHE or ~/.cache/plans-py.
vizdoom-map: $(STAMP)
	$(PY) -m plans_py.envs.vizdoom_map

clean:
	rm -rf runs .pytest_cache

docker:
	docker build -f docker/Dockerfile -t plans-py .
