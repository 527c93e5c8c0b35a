# PostgreSQL plus two amr-planner replicas on one database (docs/deploy.md), and an MQTT
# broker the replicas hear the robots on (VDA 5050; docs/service.md "VDA 5050 listener").
#   docker compose up -d --build       then   curl localhost:8081/readyz   (8082: replica 2)
# Put a load balancer in front of 8081 and 8082: any replica answers any request.
# Validated with the Compose specification's schema, not run here (docs/deploy.md).

name: amr-planner

# What both replicas share; each service below adds its own port.
x-planner: &planner
  build: .
  depends_on:
    postgres:
      condition: service_healthy
  environment:
    # The password must match the postgres service's POSTGRES_PASSWORD.
    AMR_PLANNER_DATABASE_URL: postgres://amr:${AMR_PG_PASSWORD:-amr}@postgres:5432/amr_planner
    AMR_PLANNER_BIND: 0.0.0.0:8080
    # The pool of each replica; PostgreSQL needs replicas × (this + 1) connections.
    AMR_PLANNER_MAX_CONNECTIONS: "8"
    AMR_PLANNER_LOG_FORMAT: json
    AMR_PLANNER_SHUTDOWN_GRACE_S: "30"
    AMR_PLANNER_LEASE_S: "30"
    # The robots' broker; each replica subscribes with a client id of its own. The
    # listener reconnects by itself, so the broker need not be up first.
    AMR_PLANNER_MQTT_URL: mqtt://mosquitto:1883
    AMR_PLANNER_VDA5050_INTERFACE: uagv
  healthcheck:
    # The runtime image has curl. /readyz: the database answers, a worker runs, and
    # no shutdown is in progress (503 while the replica drains).
    test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/readyz"]
    interval: 5s
    timeout: 3s
    retries: 3
    start_period: 20s
  # SIGTERM, then the shutdown grace (30 s) for running solves, then SIGKILL: keep
  # this above AMR_PLANNER_SHUTDOWN_GRACE_S.
  stop_signal: SIGTERM
  stop_grace_period: 40s
  restart: unless-stopped

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: amr
      POSTGRES_PASSWORD: ${AMR_PG_PASSWORD:-amr}
      POSTGRES_DB: amr_planner
    # 2 replicas × (8 + 1) = 18 connections, plus headroom for admin sessions.
    command: ["postgres", "-c", "max_connections=50"]
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U amr -d amr_planner -h 127.0.0.1"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  mosquitto:
    image: eclipse-mosquitto:2
    # The image's own file for a listener on 1883 with anonymous clients; the robots
    # publish here too (put authentication in front of it outside a closed network).
    command: ["mosquitto", "-c", "/mosquitto-no-auth.conf"]
    ports:
      - "1883:1883"
    restart: unless-stopped

  planner-1:
    <<: *planner
    ports:
      - "8081:8080"

  planner-2:
    <<: *planner
    ports:
      - "8082:8080"

volumes:
  pgdata:
