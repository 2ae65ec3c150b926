# DEC Lab server image.
#   docker build -t declab .
#   docker run -p 8000:8000 -v declab-data:/data declab
# The install step is scripts/install-server.sh, which .ci/run also runs (in a fresh
# virtual environment), so CI proves it without a Docker engine.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    DECLAB_PRESETS_DIR=/app/experiments \
    DECLAB_FRONTEND_DIR=/app/frontend

RUN useradd --create-home --uid 10001 declab

WORKDIR /app
COPY pyproject.toml README.md ./
COPY requirements ./requirements
COPY backend ./backend
COPY experiments ./experiments
COPY frontend ./frontend
COPY scripts ./scripts
RUN bash scripts/install-server.sh python

RUN mkdir -p /data && chown declab:declab /data
USER declab
VOLUME ["/data"]
# API + dashboard on 8000, the viser 3D viewer on 8001 and its sync endpoint on 8002.
EXPOSE 8000 8001 8002

# Bound to 0.0.0.0, the server requires API keys (create one with
#   docker exec <container> python -m declab.server.admin create-key USER --data /data).
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]

CMD ["declab", "serve", "--host", "0.0.0.0", "--port", "8000", "--data", "/data"]
