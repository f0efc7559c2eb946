# FleetSight slim image: the gateway (dashboard, REST, WebSocket), `fleetsight healthcheck`,
# `fleetsight clocks` and Zenoh clients. No torch, OpenCV or ONNX Runtime: the package goes in
# without its declared dependencies, then only deploy/requirements-slim.txt.
#   docker build -f deploy/slim.Dockerfile -t fleetsight-slim:0.1.0 .
FROM python:3.11.14-slim-bookworm

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/fleetsight
COPY deploy/requirements-slim.txt ./
RUN pip install --requirement requirements-slim.txt
COPY pyproject.toml setup.py README.md ./
COPY proto ./proto
COPY services ./services
COPY clients ./clients
RUN pip install --no-deps . \
    && useradd --system --uid 10001 --home-dir /var/lib/fleetsight --create-home fleetsight
COPY deploy/fleetsight.yaml /etc/fleetsight/fleetsight.yaml

USER 10001
WORKDIR /etc/fleetsight
HEALTHCHECK --interval=15s --timeout=10s --start-period=30s --retries=3 \
    CMD ["fleetsight", "healthcheck", "--timeout-s", "5"]
ENTRYPOINT ["fleetsight"]
CMD ["run", "gateway", "--instance", "gateway", "--config", "/etc/fleetsight/fleetsight.yaml"]
