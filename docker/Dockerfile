# One image for every longline role (plant, companion, router, monitor).
#
# With an image registry:   docker compose -f docker/compose.yaml build   (BASE=python:3.11-slim)
# Without one (this repo's test path): docker/build-base.sh makes longline-base:bookworm from
# Debian's packages and the build uses BASE=longline-base:bookworm.
# Either way longline and its dependencies are installed from wheels built on the host into
# docker/wheels/{deps,app} (docker/build-wheels.sh), with no network inside the build.
ARG BASE=python:3.11-slim
FROM ${BASE}
# the dependencies first: their layer is cached while their wheels are the same
COPY docker/wheels/deps /tmp/deps
RUN python3 -m venv /opt/longline \
 && /opt/longline/bin/pip install --no-cache-dir --no-index /tmp/deps/*.whl \
 && rm -rf /tmp/deps
COPY docker/wheels/app /tmp/app
RUN /opt/longline/bin/pip install --no-cache-dir --no-index --no-deps /tmp/app/*.whl \
 && /opt/longline/bin/pip check \
 && rm -rf /tmp/app
ENV PATH=/opt/longline/bin:$PATH \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/opt/longline/numba-cache \
    MAVLINK20=1 \
    PYTHONUNBUFFERED=1
COPY mission/examples /missions
# compile the core once at build time so that containers start in seconds
RUN longline sim /missions/paper-velocity.yaml --out /tmp/warm --no-plot >/dev/null \
 && longline plant --clock speedup=100 --duration-s 0.2 --mavlink udpin://127.0.0.1:14999 \
 && rm -rf /tmp/warm
VOLUME /data
WORKDIR /data
ENTRYPOINT ["longline"]
CMD ["--help"]
