# One image for the three processes of ephe-lab: ephe-server, ephe-agent, ephe-dashboard.
# Build from the repository root (docker/k8s/README.md: tag and push for a cluster):
#   docker build -f docker/Dockerfile -t ephe-lab:latest .

# The wheel is built in its own stage: the image gets an installed package (not an editable
# link into a source tree), and nothing of the source beyond what the wheel holds.
FROM python:3.11-slim AS wheel
WORKDIR /src
COPY pyproject.toml README.md ./
COPY ephe ./ephe
COPY server ./server
COPY agent ./agent
COPY web ./web
RUN python -m pip wheel --quiet --no-deps --wheel-dir /wheels .

FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    OPENBLAS_NUM_THREADS=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    EPHE_LOG_FORMAT=json

# OpenCV's headless wheel needs libGL-free runtime libraries only; glib for its threading.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 10001 lab && mkdir /data && chown lab /data

# A virtual environment with the role extras, installed from the wheel (non-editable).
COPY --from=wheel /wheels /wheels
RUN python -m venv /opt/ephe-lab/.venv \
    && wheel="$(ls /wheels/ephe_lab-*.whl)" \
    && /opt/ephe-lab/.venv/bin/python -m pip install --quiet "${wheel}[server,agent,web]" \
    && rm -rf /wheels
ENV PATH="/opt/ephe-lab/.venv/bin:${PATH}"

USER lab
WORKDIR /home/lab
VOLUME ["/data"]
EXPOSE 8000 8080

# ephe-server by default; compose runs ephe-agent and ephe-dashboard from the same image.
# Logs are JSON lines (EPHE_LOG_FORMAT above) for the container's log collector.
ENTRYPOINT []
CMD ["ephe-server", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/ephe.sqlite3"]
