# FleetSight perception image: camera, detector, pose and tracker (and everything else: it is the
# whole package). CPU torch and ONNX Runtime by default.
#   docker build -f deploy/perception.Dockerfile -t fleetsight-perception:0.1.0 .
# CUDA variant (docker compose --profile gpu): the same base, torch from its CUDA 12.8 index; those
# wheels carry the CUDA runtime and cuDNN, so the host needs only the NVIDIA driver and the
# NVIDIA Container Toolkit (ONNX Runtime stays the CPU build: use backend torch on the GPU)
#   docker build -f deploy/perception.Dockerfile -t fleetsight-perception:0.1.0-cuda \
#     --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 .
# BASE may name another Python 3.11 image (e.g. one with a newer Debian); not built here.
ARG BASE=python:3.11.14-slim-bookworm
FROM ${BASE}

ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# OpenCV's headless wheel still links GLib. Not version-pinned: the base image's tag fixes the
# Debian release, and its security updates replace exact versions (hadolint DL3008 waived here).
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/fleetsight
COPY pyproject.toml setup.py README.md ./
COPY proto ./proto
COPY services ./services
COPY clients ./clients
# torch comes from the index above (CPU wheels by default, no CUDA download).
RUN pip install --extra-index-url "${TORCH_INDEX}" . \
    && useradd --system --uid 10001 --home-dir /var/lib/fleetsight --create-home fleetsight \
    && mkdir -p /var/lib/fleetsight/models /var/lib/fleetsight/recordings \
    && chown -R 10001 /var/lib/fleetsight
COPY deploy/fleetsight.yaml /etc/fleetsight/fleetsight.yaml

USER 10001
WORKDIR /etc/fleetsight
VOLUME ["/var/lib/fleetsight"]
HEALTHCHECK --interval=15s --timeout=10s --start-period=120s --retries=3 \
    CMD ["fleetsight", "healthcheck", "--timeout-s", "5"]
ENTRYPOINT ["fleetsight"]
CMD ["run", "detector", "--instance", "detector", "--config", "/etc/fleetsight/fleetsight.yaml"]
