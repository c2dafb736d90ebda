# One image for every Python service of the stack: router, sim, gate, learner,
# operator (and hiril.train / hiril.up). The first argument picks the process:
#   docker run --rm --network host hiril:local router --listen tcp/127.0.0.1:7447
#   docker run --rm hiril:local train --episodes 1 --max-steps 50
#
# Builds with no network inside: Python packages come from the wheelhouse that
# services/wheelhouse.sh downloads on the host (build/wheelhouse), and the stand-in
# base from services/base-image.sh already holds the Debian packages below.
# services/build-image.sh does all three steps. Build context: the repo root
# (.dockerignore there keeps the context to what is copied here).
ARG BASE_IMAGE=debian:bookworm-slim

# --- runtime-base: Python 3.11 + the shared libraries libsumo's wheel loads at import.
FROM ${BASE_IMAGE} AS runtime-base
# Keep in step with `packages` in services/base-image.sh.
ARG RUNTIME_PACKAGES="python3 python3-venv libx11-6 libxext6 libxrender1 libgl1 libatomic1 ca-certificates"
# Installs only what the base lacks: a no-op (and offline) on the debootstrap stand-in,
# an apt-get from the Debian mirror on a pulled debian:bookworm-slim.
RUN set -eu; missing=""; \
    for p in $RUNTIME_PACKAGES; do \
      dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"; \
    done; \
    if [ -n "$missing" ]; then \
      apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $missing \
      && rm -rf /var/lib/apt/lists/*; \
    fi; \
    python3 -c 'import sys; assert sys.version_info[:2] == (3, 11), "the wheelhouse is for CPython 3.11; base has %s" % sys.version'

# --- deps: a venv filled from the wheelhouse only (--no-index: never touches PyPI).
FROM runtime-base AS deps
COPY build/wheelhouse/ /wheels/
RUN python3 -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-cache-dir --no-index --find-links /wheels --requirement /wheels/requirements.txt \
 && /opt/venv/bin/python -c 'import torch, libsumo, zenoh, gymnasium, msgspec; \
assert torch.version.cuda is None, "the wheelhouse holds a CUDA torch; it must be the 2.13.0 CPU build"; \
print("deps ok: torch", torch.__version__, "| libsumo", libsumo.__file__)'

# --- final image: the venv (not the wheels) + the project's source.
FROM runtime-base
COPY --from=deps /opt/venv /opt/venv
RUN useradd --system --uid 10001 --create-home --home-dir /home/hiril hiril \
 && mkdir -p /app/runs && chown hiril:hiril /app/runs
WORKDIR /app
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    PYTHONPATH=/app \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    OMP_NUM_THREADS=1
COPY pyproject.toml /app/
COPY services/entrypoint.sh services/healthcheck.py services/smoke_check.py /app/services/
COPY services/zenoh/ /app/services/zenoh/
# Last: the layer that changes with every code edit (warm rebuilds redo only this). It carries
# the package data too: the scenarios (hiril/sumo_scenarios) and the console's page.
COPY hiril/ /app/hiril/
USER hiril
# The console's intention view runs compiled (hiril.gate.compiled, numba): compile it here, into the
# user's numba cache (the source tree is root's), so that a gate does not spend seconds on it at
# every start; it then loads it in ~0.1 s.
RUN python -c 'from hiril.gate.compiled import warm_up; print("numba cache warmed in %.1f s" % warm_up())'
VOLUME ["/app/runs"]
EXPOSE 7447
ENTRYPOINT ["/app/services/entrypoint.sh"]
CMD ["router"]
