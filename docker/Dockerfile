# Pavlov: the app (FastAPI + simulation + viser scene) in one container.
# Build from the repository root:  docker build -f docker/Dockerfile -t pavlov .
# torch is the CPU build from PyTorch's own index (PyPI's default build carries CUDA).
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1

WORKDIR /app
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

COPY pyproject.toml README.md ./
COPY core core
COPY storage storage
COPY server server
COPY web web
# Editable, like the README's install: the dashboard pages are served from web/.
RUN pip install -e .

EXPOSE 8000
VOLUME ["/data"]
# Binds to all interfaces inside the container; SQLite under /data unless --db is given.
CMD ["pavlov", "serve", "--db", "sqlite:////data/pavlov.sqlite", "--host", "0.0.0.0", "--port", "8000"]
