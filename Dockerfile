# The swarm image: one container per robot, the recorder, the starter and the analysis of
# docker-compose.yml (written by `swarm compose`). No secret goes into it: each container mounts
# its own file made by `swarm secrets` at run time (docs/security.md).
#
# Dependencies at the exact versions of constraints.txt (tools/lock), the same the development
# venv has (tools/_env.sh): so the robots' Zenoh is the router image's version.
#
#   docker build -t swarm:0.1.0 .                  # python:3.11-slim and PyPI
#
# Offline, as tools/compose-check builds it (no registry: a Debian base made by mmdebstrap and
# every wheel downloaded beforehand into a directory mounted at /wheels for the build only):
#
#   podman build --build-arg BASE=localhost/swarm-base:bookworm -v "$PWD/wheels:/wheels:ro" .
ARG BASE=docker.io/library/python:3.11-slim-bookworm
FROM ${BASE}

# The unprivileged user the processes run as unless compose says `user:` (docker-compose.yml
# runs them as the invoking user, so that the files they write are that user's).
RUN groupadd --gid 10001 swarm \
    && useradd --uid 10001 --gid 10001 --home-dir /app --no-create-home \
        --shell /usr/sbin/nologin swarm
WORKDIR /app

# Dependencies first, from pyproject.toml and the pins alone (a stub package stands in for the
# source), so that this layer is built again only when they change; then the project itself.
COPY constraints.txt pyproject.toml README.md /src/
RUN set -eu; \
    python3 -m venv /opt/swarm; \
    if [ -d /wheels ]; then from="--no-index --find-links /wheels"; else from=""; fi; \
    mkdir /src/swarm && touch /src/swarm/__init__.py; \
    PIP_CONSTRAINT=/src/constraints.txt /opt/swarm/bin/pip install --no-cache-dir \
        --disable-pip-version-check $from /src; \
    /opt/swarm/bin/pip uninstall --yes --quiet swarm; \
    rm -rf /src/swarm /src/build /src/*.egg-info
COPY swarm /src/swarm
RUN set -eu; \
    if [ -d /wheels ]; then from="--no-index --find-links /wheels"; else from=""; fi; \
    PIP_CONSTRAINT=/src/constraints.txt /opt/swarm/bin/pip install --no-cache-dir \
        --disable-pip-version-check --no-deps $from /src; \
    rm -rf /src
COPY configs ./configs

# Any uid may run it: HOME and matplotlib's cache in /tmp, nothing written under /app but the
# mounted output directory.
ENV PATH=/opt/swarm/bin:$PATH HOME=/tmp MPLCONFIGDIR=/tmp/matplotlib MPLBACKEND=Agg \
    PYTHONUNBUFFERED=1
USER 10001:10001
ENTRYPOINT ["swarm"]
CMD ["--help"]
