# One image for the three processes of ephe-lab: ephe-server, ephe-agent, ephe-dashboard.
# Build from the repository root:  docker build -f docker/Dockerfile -t ephe-lab .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    OPENBLAS_NUM_THREADS=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# OpenCV's headless wheel needs libGL-free runtime libraries only; glib for its threading.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 10001 lab && mkdir /data && chown lab /data
WORKDIR /opt/ephe-lab
COPY pyproject.toml README.md ./
COPY ephe ./ephe
COPY server ./server
COPY agent ./agent
COPY web ./web
COPY bench ./bench
COPY scripts ./scripts

# The same install as the README's quick start: a virtual environment with the role extras.
RUN python -m venv /opt/ephe-lab/.venv \
    && /opt/ephe-lab/.venv/bin/python -m pip install --quiet -e ".[server,postgres,agent,web]"
ENV PATH="/opt/ephe-lab/.venv/bin:${PATH}"

USER lab
WORKDIR /home/lab
VOLUME ["/data"]
EXPOSE 8000 8080

# ephe-server by default; compose runs ephe-agent and ephe-dashboard from the same image.
ENTRYPOINT []
CMD ["ephe-server", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/ephe.sqlite3"]
