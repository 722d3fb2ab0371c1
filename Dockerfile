# The swarm image: one container per robot, the recorder and the starter (docker-compose.yml).
# No secret goes into the image: each container mounts its own file made by `swarm secrets`
# at run time (docker-compose.yml, docs/security.md).
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY swarm ./swarm
RUN pip install --no-cache-dir .
COPY configs ./configs
ENTRYPOINT ["swarm"]
