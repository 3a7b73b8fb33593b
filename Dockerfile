# gtp service image: `docker build -t gtp .` then
#   docker run -p 8000:8000 -v gtp-data:/data -e GTP_API_TOKENS=secret gtp
# Stage 1 builds wheels for gtp and its `server` extra at the versions pinned in constraints.txt;
# stage 2 installs them offline, so the runtime image carries no compiler, no pip cache and no
# source tree.

FROM python:3.11-slim AS build
WORKDIR /src
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
COPY pyproject.toml README.md constraints.txt ./
COPY gtp ./gtp
# gtp/examples links here: the design files are the API's request examples (in the wheel).
COPY examples ./examples
RUN pip wheel --wheel-dir /wheels --constraint constraints.txt '.[server]' \
    && cp constraints.txt /wheels/

FROM python:3.11-slim
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    GTP_DB=/data/gtp.sqlite3
RUN useradd --system --uid 10001 --create-home --home-dir /home/gtp gtp \
    && mkdir /data && chown gtp:gtp /data
COPY --from=build /wheels /tmp/wheels
# Only the wheelhouse is visible (--no-index), so `gtp` is the wheel built above; the same pins.
RUN pip install --no-index --find-links=/tmp/wheels --constraint /tmp/wheels/constraints.txt \
        'gtp[server]' \
    && rm -rf /tmp/wheels
USER 10001:10001
WORKDIR /home/gtp
# Compile the simulation kernel now (numba, ~10 s) into ~/.cache/gtp/numba, so the container's
# first simulation loads it in a fraction of a second instead.
RUN printf '%s' '{"graph": {"laplacian": [[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0], [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]]}, "axis": [1, 2, 3], "simulation": {"t_sim": 0.01}}' > /tmp/warm.json \
    && gtp simulate /tmp/warm.json > /dev/null && rm /tmp/warm.json
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('GTP_PORT', '8000') + '/healthz', timeout=4)"]
CMD ["gtp", "serve", "--host", "0.0.0.0"]
