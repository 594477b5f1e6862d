# plans-py: `make demo` runs the pipeline end to end on a small config; `make test` runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-slow lint demo reproduce benchmarks vizdoom-map clean docker

$(STAMP): pyproject.toml scripts/install.sh
	scripts/install.sh $(VENV)
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

demo: $(STAMP)
	$(VENV)/bin/plans generate karel runs/demo/karel --num-train 200 --num-test 50 --num-val 50
	$(VENV)/bin/plans show runs/demo/karel 1 --out runs/demo/program1.png

benchmarks: $(STAMP)
	$(PY) benchmarks/generate.py

# The ViZDoom room (a WAD written by src/plans_py/envs/vizdoom_map.py, no external tool). It is also
# built automatically on first use, into $$PLANS_CACHE or ~/.cache/plans-py.
vizdoom-map: $(STAMP)
	$(PY) -m plans_py.envs.vizdoom_map

clean:
	rm -rf runs .pytest_cache

docker:
	docker build -f docker/Dockerfile -t plans-py .
