# The ACS gateway as containers, one service per process, one image (Dockerfile).
#
#   docker compose up                   # main job: server, agent, evaluator, Rerun recorder
#   docker compose --profile train up   # trains INSTEAD: server with K worlds, agent, trainer
#   docker compose --profile eval up    # evaluates ${ACS_CHECKPOINT} (default runs/train)
#   docker compose --profile main --profile dis up   # main job + its battle as DIS PDUs
#
# "Instead" works through .env, which sets COMPOSE_PROFILES=main: compose uses the profiles
# given with --profile when there are any and COMPOSE_PROFILES only otherwise (compose-go
# cli.WithDefaultProfiles), and every service here belongs to a profile. acs-up resolves
# profiles, .env and ${VAR:-default} the same way (launch/compose.py). docs/deploy.md.
# Every service talks to its server's Zenoh router over the compose network; multicast
# scouting is off (Docker networks have none). ./runs holds checkpoints, reports, recordings.
# Each server exits after ${ACS_IDLE_TIMEOUT:-120} s without a client (acs-server --idle-timeout),
# so a lost launcher never leaves one running (docs/reliability.md).
# One file for compose v2 and the Debian docker-compose 1.29: no top-level `name:` (1.29
# refuses it); the project name is COMPOSE_PROJECT_NAME of .env. The image builds offline with
# ACS_BASE_IMAGE / ACS_PIP_OFFLINE (docs/deploy.md#air-gapped-build; scripts/compose-check.sh).

x-acs-service: &acs-service
  image: acs-gateway:latest
  # Not root: the host user's ids, so that what lands in runs/ is the user's to keep or delete
  # (export ACS_UID=$(id -u) ACS_GID=$(id -g) first; the image's own user is 1000:1000).
  user: "${ACS_UID:-1000}:${ACS_GID:-1000}"
  build:
    context: .
    args:
      BASE_IMAGE: ${ACS_BASE_IMAGE:-python:3.11-slim}
      PIP_OFFLINE: ${ACS_PIP_OFFLINE:-0}
  environment:
    ACS_ZENOH_CONNECT: tcp/server:7447
  volumes:
    - ${ACS_RUNS_DIR:-./runs}:/app/runs

x-health: &health
  interval: 5s
  timeout: 5s
  retries: 12
  start_period: 10s

services:
  # -- main: fly the shipped trained policy, evaluate it and record it --------------------
  server:
    <<: *acs-service
    profiles: [main]
    command: ["acs-server", "--sim", "demo", "--scenario", "wargame", "--agents", "3",
              "--idle-timeout", "${ACS_IDLE_TIMEOUT:-120}", "--listen", "tcp/0.0.0.0:7447"]
    environment: {}
    ports:
      - "${ACS_HOST_PORT:-7447}:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "acs_bridge.health", "--sim", "demo",
             "--connect", "tcp/127.0.0.1:7447"]

  evaluator:
    <<: *acs-service
    profiles: [main]
    command: ["acs-evaluator", "--sim", "demo", "--episodes", "20",
              "--out", "runs/${ACS_RUN_NAME:-compose}-eval.json"]
    depends_on:
      server:
        condition: service_healthy

  visualiser:
    <<: *acs-service
    profiles: [main]
    command: ["acs-viz", "--sim", "demo", "--out", "runs/${ACS_RUN_NAME:-compose}.rrd"]
    depends_on:
      server:
        condition: service_healthy

  agent:
    <<: *acs-service
    profiles: [main]
    command: ["acs-agent", "--shipped", "--sim", "demo"]
    depends_on:
      server:
        condition: service_healthy
      evaluator:
        condition: service_started
      visualiser:
        condition: service_started

  # -- train: K worlds, the trainer learning from their frames, its agent acting -----------
  train-server:
    <<: *acs-service
    profiles: [train]
    command: ["acs-server", "--sim", "train", "--scenario", "wargame", "--agents", "3",
              "--worlds", "${ACS_TRAIN_WORLDS:-16}", "--command-timeout", "30",
              "--idle-timeout", "${ACS_IDLE_TIMEOUT:-120}", "--listen", "tcp/0.0.0.0:7447"]
    environment: {}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "acs_bridge.health", "--sim", "train",
             "--connect", "tcp/127.0.0.1:7447"]

  trainer:
    <<: *acs-service
    profiles: [train]
    command: ["acs-trainer", "--sim", "train", "--algo", "${ACS_TRAIN_ALGO:-maddpg}",
              "--out", "runs/train", "--minutes", "${ACS_TRAIN_MINUTES:-30}", "--pace",
              "--scenario-source", "wargame"]
    environment:
      ACS_ZENOH_CONNECT: tcp/train-server:7447
      ACS_TRAIN_SET: ${ACS_TRAIN_SET:-}
    depends_on:
      train-server:
        condition: service_healthy

  train-agent:
    <<: *acs-service
    profiles: [train]
    command: ["acs-agent", "--sim", "train", "--train", "--idle-timeout", "60"]
    environment:
      ACS_ZENOH_CONNECT: tcp/train-server:7447
    depends_on:
      train-server:
        condition: service_healthy
      trainer:
        condition: service_started

  # -- eval: a checkpoint flown deterministically, Table-1 metrics as JSON -----------------
  eval-server:
    <<: *acs-service
    profiles: [eval]
    command: ["acs-server", "--sim", "eval", "--scenario", "wargame", "--agents", "3",
              "--worlds", "8", "--seed", "12345", "--idle-timeout", "${ACS_IDLE_TIMEOUT:-120}",
              "--listen", "tcp/0.0.0.0:7447"]
    environment: {}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "acs_bridge.health", "--sim", "eval",
             "--connect", "tcp/127.0.0.1:7447"]

  eval-evaluator:
    <<: *acs-service
    profiles: [eval]
    command: ["acs-evaluator", "--sim", "eval", "--episodes", "${ACS_EVAL_EPISODES:-100}",
              "--out", "runs/eval.json"]
    environment:
      ACS_ZENOH_CONNECT: tcp/eval-server:7447
    depends_on:
      eval-server:
        condition: service_healthy

  eval-agent:
    <<: *acs-service
    profiles: [eval]
    command: ["acs-agent", "${ACS_CHECKPOINT:-runs/train/policy.pt}", "--sim", "eval"]
    environment:
      ACS_ZENOH_CONNECT: tcp/eval-server:7447
    depends_on:
      eval-server:
        condition: service_healthy
      eval-evaluator:
        condition: service_started

  # -- dis: the main job's battle as DIS Entity State PDUs (docs/dis.md) -------------------
  # docker compose --profile main --profile dis up. Inside the container 127.0.0.1 is the
  # container itself: point ACS_DIS_ADDRESS at the DIS receiver (a host, or a broadcast
  # address with ACS_DIS_ARGS=--broadcast).
  dis:
    <<: *acs-service
    profiles: [dis]
    command: ["acs-dis", "--sim", "demo", "--address", "${ACS_DIS_ADDRESS:-127.0.0.1}",
              "--port", "${ACS_DIS_PORT:-3000}", "--exercise", "${ACS_DIS_EXERCISE:-1}"]
    depends_on:
      server:
        condition: service_healthy
