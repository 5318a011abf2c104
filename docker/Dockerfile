# hexftc: one slim image for every process of the SITL stack (plant, companion, mission).
#   docker build -f docker/Dockerfile -t hexftc .
# The package is installed exactly as `make` installs it (same pyproject, same entry point
# `hexftc`), without the `dev` extra that only the test suite needs.
FROM python:3.11-slim AS base

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/opt/hexftc/numba-cache

RUN useradd --create-home --uid 1000 --user-group hexftc

WORKDIR /src
COPY pyproject.toml README.md ./
COPY hexcore ./hexcore
COPY hexftc ./hexftc
COPY sitl_plant ./sitl_plant
COPY companion ./companion
COPY mission ./mission
RUN python -m pip install --upgrade pip \
 && python -m pip install . \
 && mkdir -p "$NUMBA_CACHE_DIR" /runs /run/hexftc \
 && chown -R hexftc:hexftc "$NUMBA_CACHE_DIR" /runs /run/hexftc

USER hexftc
WORKDIR /home/hexftc
# Compile the numba kernels once at build time so containers start in about a second.
RUN hexftc sim --scenario hover --duration 1 --json > /dev/null

ENTRYPOINT ["hexftc"]
CMD ["--help"]
