# The main job as containers: `docker compose up` starts the ACS-like server, an agent, the
# evaluator and the Rerun recorder writing to ./runs. Every service talks to the server's
# Zenoh router over the compose network; multicast scouting is off (Docker has none).
name: acs-gateway

x-acs-service: &acs-service
  image: acs-gateway:latest
  build: .
  environment:
    ACS_ZENOH_CONNECT: tcp/server:7447
  volumes:
    - ./runs:/app/runs

services:
  server:
    <<: *acs-service
    command: ["acs-server", "--sim", "demo", "--scenario", "wargame", "--agents", "3",
              "--listen", "tcp/0.0.0.0:7447"]
    environment: {}
    ports:
      - "7447:7447"
    healthcheck:
      test: ["CMD", "python", "-m", "acs_bridge.health", "--sim", "demo",
             "--connect", "tcp/127.0.0.1:7447"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s

  evaluator:
    <<: *acs-service
    command: ["acs-evaluator", "--sim", "demo", "--episodes", "20",
              "--json", "runs/compose-eval.json"]
    depends_on:
      server:
        condition: service_healthy

  visualiser:
    <<: *acs-service
    command: ["acs-viz", "--sim", "demo", "--save", "runs/compose.rrd"]
    depends_on:
      server:
        condition: service_healthy

  agent:
    <<: *acs-service
    command: ["acs-agent", "--sim", "demo"]
    depends_on:
      server:
        condition: service_healthy
      evaluator:
        condition: service_started
      visualiser:
        condition: service_started
