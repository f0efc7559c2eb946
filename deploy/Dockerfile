# One image for every FleetSight service; the container's command picks the service.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/fleetsight
COPY pyproject.toml setup.py README.md ./
COPY proto ./proto
COPY services ./services
# torch is pinned to the CPU build: the index below serves it without the CUDA wheels.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu .
COPY deploy/fleetsight.yaml /etc/fleetsight/fleetsight.yaml

USER nobody
ENTRYPOINT ["fleetsight"]
CMD ["run", "gateway", "--config", "/etc/fleetsight/fleetsight.yaml"]
