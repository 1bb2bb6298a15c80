# cfbs and sim-bridge in one image (entry point `cfbs`; `sim-bridge` beside it).
#
#   docker compose -f docker/compose.yaml up          # builds this file, target `runtime`
#   docker build -f docker/Dockerfile -t cfbs .       # from the repository root
#
# Stages:
#   builder  the pinned Rust toolchain (the workspace's rust-version), `cargo build --release --locked`
#   runtime  Debian slim, a non-root user, both binaries, params/  (the default target)
#   local    the same layout FROM scratch, fed with binaries and their shared libraries staged
#            on the host in docker/.local/rootfs/ (docker/test.sh does this where no registry
#            is reachable); not for users.

ARG RUST_VERSION=1.85
ARG DEBIAN_RELEASE=bookworm

FROM rust:${RUST_VERSION}-slim-${DEBIAN_RELEASE} AS builder
WORKDIR /src
# Only what the build reads (see /.dockerignore).
COPY . .
RUN cargo build --release --locked --workspace --bins \
 && install -D -m 0755 target/release/cfbs target/release/sim-bridge -t /out/usr/local/bin

FROM debian:${DEBIAN_RELEASE}-slim AS runtime
# uid/gid 10001: no clash with a host user that might own a bind-mounted folder.
RUN groupadd --system --gid 10001 cfbs \
 && useradd --system --uid 10001 --gid cfbs --home-dir /var/lib/cfbs --shell /usr/sbin/nologin cfbs \
 && install -d -o cfbs -g cfbs -m 0755 /var/lib/cfbs
COPY --from=builder /out/usr/local/bin/ /usr/local/bin/
COPY params/ /usr/share/cfbs/params/
# The daemon's parameter file: a named volume mounted on /var/lib/cfbs starts as a copy of this
# (Docker and Podman copy an image's content into an empty named volume), and PARAM_SET writes
# persist into it (temp file + rename in that folder, so the folder is the volume).
COPY --chown=10001:10001 params/default.toml /var/lib/cfbs/params.toml
USER 10001:10001
WORKDIR /usr/share/cfbs
# 14560/udp: the vehicle (simulator) link; 14551/udp: ground stations dial in here.
EXPOSE 14560/udp 14551/udp
ENTRYPOINT ["cfbs"]
CMD ["run", "--params", "/var/lib/cfbs/params.toml", "--vehicle", "0.0.0.0:14560", "--gcs", "udpin:0.0.0.0:14551"]

FROM scratch AS local
# docker/.local/rootfs/: /usr/local/bin/{cfbs,sim-bridge}, the libraries `ldd` lists, /bin/sh
# (podman-compose 1.0 runs every health check through /bin/sh -c), /etc/passwd and /etc/group
# with the cfbs user, /usr/share/cfbs/params/; docker/.local/state/: params.toml.
COPY docker/.local/rootfs/ /
COPY --chown=10001:10001 docker/.local/state/ /var/lib/cfbs/
USER 10001:10001
WORKDIR /usr/share/cfbs
EXPOSE 14560/udp 14551/udp
ENTRYPOINT ["cfbs"]
CMD ["run", "--params", "/var/lib/cfbs/params.toml", "--vehicle", "0.0.0.0:14560", "--gcs", "udpin:0.0.0.0:14551"]
