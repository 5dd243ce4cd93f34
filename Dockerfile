# One image for every service of compose.yaml: server, agent, trainer, evaluator, visualiser
# (and acs-router for scale-out, docs/deploy.md). Every Python package is installed at the
# version constraints.txt pins, into a virtual environment at /opt/venv.
#
#   docker build -t acs-gateway:latest .          # online: python:3.11-slim, PyPI, CPU torch
#   docker build -t acs-gateway:latest --build-arg BASE_IMAGE=acs-base:bookworm \
#       --build-arg PIP_OFFLINE=1 .               # air-gapped: a local base and ./wheelhouse
#
# The offline build needs no network at all: scripts/compose-check.sh makes the base image
# from Debian packages (debootstrap + docker import) and the wheelhouse with pip on the host
# (docs/deploy.md#air-gapped-build). Any base works that has python3 (>= 3.11, as
# pyproject.toml requires) with its venv module; an offline wheelhouse must be built for the
# same Python version and must hold the CPU build of torch.
ARG BASE_IMAGE=python:3.11-slim

# -- dependencies: built in a stage of their own so the wheelhouse never reaches the image --
FROM ${BASE_IMAGE} AS deps
ARG PIP_OFFLINE=0
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 PIP_ROOT_USER_ACTION=ignore \
    PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
RUN python3 -m venv /opt/venv
# `wheelhous[e]` matches ./wheelhouse when there is one and nothing otherwise (online build).
COPY constraints.txt wheelhous[e] /tmp/pip/
# CPU torch first, alone (--no-deps: the CPU index need not carry its dependencies' pins), so
# nothing can pull a CUDA build; the runtime section then finds it already satisfied.
RUN set -eu; cd /tmp/pip; \
    if [ "$PIP_OFFLINE" = 1 ]; then from="--no-index --find-links /tmp/pip"; \
    else from="--index-url $TORCH_INDEX"; fi; \
    pip install $from --no-deps -c constraints.txt "torch==2.13.0"
# Then the runtime section of constraints.txt: every package the image needs, pinned (so the
# layers above depend on constraints.txt alone, not on pyproject.toml), and opendis for acs-dis
# without its dependencies (its metadata pins numpy<2; docs/dis.md). Checked: CPU torch.
RUN set -eu; cd /tmp/pip; \
    if [ "$PIP_OFFLINE" = 1 ]; then from="--no-index --find-links /tmp/pip"; else from=""; fi; \
    sed -n '/^# -- runtime/,/^# -- dev/{/^[A-Za-z0-9]/p}' constraints.txt > runtime.txt; \
    pip install $from -c constraints.txt -r runtime.txt; \
    pip install $from --no-deps "opendis==1.0"; \
    python -c "import sys, torch; v = torch.version.cuda; \
sys.exit(f'torch {torch.__version__} is a CUDA build ({v}); the image takes the CPU one' if v else 0)"

# -- the image: the environment above, then this project (no dependency resolved here) ------
FROM ${BASE_IMAGE}
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 PIP_ROOT_USER_ACTION=ignore \
    PYTHONUNBUFFERED=1 LANG=C.UTF-8 VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
COPY --from=deps /opt/venv /opt/venv
WORKDIR /app
COPY pyproject.toml README.md ./
COPY acs_bridge acs_bridge
COPY sim_server sim_server
COPY agents agents
COPY launch launch
COPY bench bench
COPY apps apps
COPY study study
COPY policies policies
# No dependency is resolved here; `pip check` fails the build if the runtime section of
# constraints.txt lacks one that pyproject.toml asks for (all it may report is opendis's
# numpy<2 pin, which acs-dis does not need: docs/dis.md). The numba kernels are compiled
# into the image's cache (sim_server/kernels/__pycache__), so a container's server starts in
# under a second instead of 8-12 s (on a CPU other than the build host's, numba compiles once
# more at the first start).
RUN set -eu; \
    pip install --no-index --no-deps --no-build-isolation .; \
    { pip check || true; } | grep -v -e '^opendis 1.0 has requirement numpy' \
        -e '^No broken requirements found' > /tmp/pip-check.txt || true; \
    if [ -s /tmp/pip-check.txt ]; then cat /tmp/pip-check.txt; exit 1; fi; \
    python -m rerun analytics disable >/dev/null 2>&1 || true; \
    python -c "import acs_bridge.host, apps.server, apps.agent, apps.viz, opendis"; \
    python -c "from sim_server.kernels.step import warm_up; print(warm_up().line())"; \
    useradd --uid 1000 --user-group --no-create-home --home-dir /tmp acs
# Not root: every service runs as uid 1000 (compose.yaml runs them as ${ACS_UID}:${ACS_GID},
# the host user, so the files in runs/ are the host user's). HOME is /tmp, writable by any uid
# the host passes, for the caches of numba (should the CPU differ from the build host's),
# matplotlib and Rerun.
ENV HOME=/tmp
USER 1000:1000
CMD ["acs-server", "--help"]
