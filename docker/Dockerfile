# plans-py with Racket 8, Rosette 4 and torch (docs/reproduce.md, "Docker").
#   make docker            (docker build -f docker/Dockerfile -t plans-py .)
#   docker run --rm plans-py make test
#   docker run --rm -v $PWD/runs:/work/runs plans-py plans reproduce --config configs/karel-quick.toml --out runs/q
#   docker run --rm --gpus all -v $PWD/runs:/work/runs plans-py make reproduce   (torch build: TORCH_INDEX_URL below)
# tests/test_docker.py checks this file against the repository and the Makefile.
FROM python:3.11-slim-bookworm

RUN apt-get update \
    && apt-get install -y --no-install-recommends racket make git \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /work
# Everything `make test` reads. src/plans_py/configs is a symlink to ../../configs, which COPY keeps as
# a link, so configs/ goes to /work/configs, where the link points.
COPY pyproject.toml README.md Makefile ./
COPY scripts ./scripts
COPY src ./src
COPY configs ./configs
COPY tests ./tests
COPY benchmarks ./benchmarks
COPY docs ./docs
COPY docker ./docker

# The venv of every make target in the image (the Makefile's VENV).
ENV VENV=/opt/venv

# A torch build from another index, e.g. https://download.pytorch.org/whl/cpu for a CPU-only image, put
# into the venv before install.sh, whose pip keeps it since it matches pyproject.toml's pin. Empty:
# install.sh takes torch from PyPI.
ARG TORCH_INDEX_URL=
RUN if [ -n "$TORCH_INDEX_URL" ]; then \
      torch=$(python3 -c 'import tomllib; print(next(d for d in tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"] if d.startswith("torch")))') \
      && python3 -m venv "$VENV" \
      && "$VENV/bin/python" -m pip install "$torch" --index-url "$TORCH_INDEX_URL"; \
    fi

# `make install`: scripts/install.sh, then the Makefile's stamp, so `make test` does not install again.
RUN make install
ENV PATH=$VENV/bin:$PATH

# Rosette 4 from the Racket package catalog, using the z3 that the z3-solver wheel installed.
RUN scripts/install-rosette.sh "$VENV"

CMD ["plans", "--help"]
