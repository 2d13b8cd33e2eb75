# lprnet with Docker Compose or podman-compose: a serving replica and a training worker sharing
# one model volume. The worker accepts Train and writes versions there; serving refuses Train and
# re-reads the repository's DEFAULT every 10 s, so `set-default` on the worker reaches it.
#   docker compose -f docker/compose.yaml up -d          (builds the image if missing)
#   CONTAINERS_CONF=docker/containers.conf podman-compose -f docker/compose.yaml up -d
#     (after docker/build.sh; see docs/DEPLOY.md)
name: lprnet
services:
  serve:
    image: localhost/lprnet:latest
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9090",
              "--model-root", "/var/lib/lprnet/models", "--no-training", "--drain-seconds", "20"]
    ports: ["127.0.0.1:50051:50051", "127.0.0.1:9090:9090"]
    volumes: ["models:/var/lib/lprnet/models"]
    stop_grace_period: 30s
    restart: unless-stopped
  train:
    image: localhost/lprnet:latest
    command: ["--listen", "0.0.0.0:50051", "--model-root", "/var/lib/lprnet/models",
              "--max-jobs", "4", "--drain-seconds", "20"]
    ports: ["127.0.0.1:50052:50051"]
    volumes: ["models:/var/lib/lprnet/models"]
    stop_grace_period: 30s
    restart: unless-stopped
volumes:
  models: {}
