# The cfbs daemon and the bundled F-16 simulator on a private network; ground stations on the
# host dial in on UDP 127.0.0.1:14551 (README, "Containers").
#
#   docker compose -f docker/compose.yaml up --build        # or: podman-compose -f docker/compose.yaml up
#   docker compose -f docker/compose.yaml --profile mavproxy up   # + MAVProxy in a container
#
# Settings (environment or an .env file beside this one):
#   CFBS_GCS_BIND   host address the ground-station port is published on (default 127.0.0.1;
#                   0.0.0.0 lets other machines fly the vehicle: set a signing key first)
#   CFBS_GCS_PORT   host UDP port (default 14551)
#   CFBS_IMAGE      image tag (default cfbs:latest; docker/test.sh builds its own and runs
#                   this file with --no-build)

x-cfbs-image: &cfbs-image
  image: ${CFBS_IMAGE:-cfbs:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
    target: runtime

services:
  cfbs:
    <<: *cfbs-image
    # The image's default command, spelled out: the parameter file on the volume (PARAM_SET
    # persists there), the vehicle link for the simulator, ground stations dial in on 14551.
    command: ["run", "--params", "/var/lib/cfbs/params.toml", "--vehicle", "0.0.0.0:14560",
              "--gcs", "udpin:0.0.0.0:14551"]
    ports:
      - "${CFBS_GCS_BIND:-127.0.0.1}:${CFBS_GCS_PORT:-14551}:14551/udp"
    volumes:
      - cfbs-params:/var/lib/cfbs
    networks: [flight]
    # Healthy: the daemon answers a ground station's HEARTBEAT on its udpin port.
    healthcheck:
      test: ["CMD", "cfbs", "ping", "127.0.0.1:14551", "--timeout-ms", "2000"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s
    stop_grace_period: 5s
    restart: unless-stopped

  sim:
    <<: *cfbs-image
    entrypoint: ["sim-bridge"]
    # Real time on the wall clock, until stopped; the paper's plant and initial condition.
    # `cfbs` is looked up again when the daemon goes silent (a restarted container moves).
    command: ["run", "--realtime", "--cfbs", "cfbs:14560"]
    depends_on:
      cfbs:
        condition: service_healthy
    networks: [flight]
    # Healthy: the vehicle it flies reports ACTIVE (engaged, states arriving from this simulator).
    healthcheck:
      test: ["CMD", "cfbs", "ping", "cfbs:14551", "--active", "--timeout-ms", "2000"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s
    stop_grace_period: 5s
    restart: unless-stopped

  # Optional: MAVProxy in a container, a console on the vehicle that also forwards it to
  # QGroundControl on the host (udpout to the host's 14550, where QGC listens by default).
  #   docker compose -f docker/compose.yaml --profile mavproxy run --rm mavproxy
  mavproxy:
    profiles: [mavproxy]
    image: ${CFBS_MAVPROXY_IMAGE:-cfbs-mavproxy:latest}
    build:
      context: .
      dockerfile: mavproxy.Dockerfile
    command: ["--master=udpout:cfbs:14551", "--out=udpout:host.docker.internal:14550",
              "--state-basedir=/tmp", "--cmd=set param_ftp false"]
    extra_hosts:
      - "host.docker.internal:host-gateway"
    depends_on:
      cfbs:
        condition: service_healthy
    networks: [flight]
    stdin_open: true
    tty: true

networks:
  flight: {}

volumes:
  cfbs-params: {}
