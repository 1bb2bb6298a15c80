# cfbs and sim-bridge in one image (entry point `cfbs`; `sim-bridge` beside it).
#
#   docker compose -f docker/compose.yaml up --build   # builds this file's `runtime` stage
#   docker build -f docker/Dockerfile -t cfbs .       # the same, from the repository root
#
# Stages: `builder`, a pinned Rust running `cargo build --release --locked`; `runtime`, Debian
# slim with a non-root user, both binaries and params/. The builder is Rust 1.89, not the
# workspace's declared rust-version (1.85): Cargo.lock's nalgebra 0.35 and wide 1.7 need 1.89,
# mavlink-core/-bindgen 0.21 and sha2 0.11 need 1.88, and cargo 1.85 refuses to build them.
# Without a registry (docker/test.sh on CI) the runtime stage is built from local parts:
# `--build-context builder=<dir holding out/usr/local/bin/{cfbs,sim-bridge}>` stands in for the
# builder stage and `--build-arg RUNTIME_BASE=<a local Debian bookworm image>` for the base.

ARG RUST_IMAGE=docker.io/library/rust:1.89-slim-bookworm
ARG RUNTIME_BASE=docker.io/library/debian:bookworm-slim

FROM ${RUST_IMAGE} AS builder
WORKDIR /src
# Only what the build reads (see /.dockerignore).
COPY . .
RUN cargo build --release --locked --workspace --bins \
 && install -D -m 0755 -t /out/usr/local/bin target/release/cfbs target/release/sim-bridge

FROM ${RUNTIME_BASE} AS runtime
# uid/gid 10001: no clash with a host user that owns a bind-mounted folder.
RUN groupadd --gid 10001 cfbs \
 && useradd --uid 10001 --gid cfbs --no-create-home --home-dir /var/lib/cfbs --shell /usr/sbin/nologin cfbs \
 && install -d -o cfbs -g cfbs -m 0755 /var/lib/cfbs
COPY --from=builder /out/usr/local/bin/ /usr/local/bin/
COPY params/ /usr/share/cfbs/params/
# The daemon's parameter file. A named volume mounted on /var/lib/cfbs starts as a copy of this
# folder (Docker and Podman copy an image's content into an empty named volume), and PARAM_SET
# writes persist into it (temp file + rename in that folder, so the folder must be the volume).
COPY --chown=10001:10001 params/default.toml /var/lib/cfbs/params.toml
USER 10001:10001
WORKDIR /usr/share/cfbs
# 14560/udp: the vehicle (simulator) link; 14551/udp: ground stations dial in.
EXPOSE 14560/udp 14551/udp
ENTRYPOINT ["cfbs"]
CMD ["run", "--params", "/var/lib/cfbs/params.toml", "--vehicle", "0.0.0.0:14560", "--gcs", "udpin:0.0.0.0:14551"]
