# plans-py with Racket 8, Rosette 4 and torch; the entry point is `plans`.
#   make docker            (docker build -f docker/Dockerfile -t plans-py .)
#   docker run --rm -v $PWD/runs:/work/runs plans-py reproduce --config configs/karel-quick.toml --out runs/q
FROM python:3.11-slim-bookworm

RUN apt-get update \
    && apt-get install -y --no-install-recommends racket make git \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /work
COPY pyproject.toml README.md Makefile ./
COPY scripts ./scripts
COPY src ./src
COPY rosette ./rosette
COPY configs ./configs

# The same install step as `make install` (scripts/install.sh), into /opt/venv.
RUN scripts/install.sh /opt/venv
ENV PATH=/opt/venv/bin:$PATH

# Rosette 4 from the Racket package catalog, using the z3 that the z3-solver wheel installed.
RUN scripts/install-rosette.sh /opt/venv

ENTRYPOINT ["plans"]
CMD ["--help"]
