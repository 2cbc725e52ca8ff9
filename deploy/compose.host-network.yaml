# An override of compose.yaml that puts every service on the host's network, for
# deploy/container_test.sh: on the project's machines test traffic may only go to loopback, and
# Compose's bridge network uses private-range addresses. PostgreSQL listens on the host's port
# 5432, the API on 8080 and the workers' health endpoints on 8081 and 8082: one host, so each
# worker gets its own health port, hence two worker services of one replica each instead of one
# of two replicas. The store URL points at 127.0.0.1.
#
#   podman-compose -p portrait3d -f deploy/compose.yaml -f deploy/compose.host-network.yaml up -d
#   docker compose -f deploy/compose.yaml -f deploy/compose.host-network.yaml up -d
services:
  postgres:
    network_mode: host

  api:
    network_mode: host
    environment:
      PORTRAIT3D_STORE: postgresql://portrait3d:${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}@127.0.0.1:5432/portrait3d

  worker:
    network_mode: host
    environment:
      PORTRAIT3D_STORE: postgresql://portrait3d:${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}@127.0.0.1:5432/portrait3d
      PORTRAIT3D_HEALTH_PORT: "8081"
    deploy:
      replicas: 1

  # The second worker: compose.yaml's worker (read again from that file, so both tools resolve it
  # alike: podman-compose 1.0.3 shares nested settings between a service and one that extends it
  # from the same file) with the next health port.
  worker-2:
    extends:
      file: compose.yaml
      service: worker
    network_mode: host
    environment:
      PORTRAIT3D_STORE: postgresql://portrait3d:${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}@127.0.0.1:5432/portrait3d
      PORTRAIT3D_HEALTH_PORT: "8082"
    deploy:
      replicas: 1
