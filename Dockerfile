# syntax=docker/dockerfile:1
#
# suitgraph in a container. The image listens on 0.0.0.0:8080, so it
# REQUIRES access tokens: without them the server refuses to start (it only
# ever serves unauthenticated on loopback). Run it, for example, as
#
#   docker build -t suitgraph .
#   docker run -p 8080:8080 -v suitgraph-data:/data \
#     -e SUITGRAPH_TOKENS='read:r3ad,robot:r0b0t,admin:adm1n' suitgraph
#
# or keep the tokens out of the environment with a mounted file:
#   -v ./tokens:/run/secrets/tokens:ro -e SUITGRAPH_TOKENS=@/run/secrets/tokens

FROM rust:1.95-slim-bookworm AS builder
WORKDIR /build
COPY . .
# The cache mounts keep the registry and compiled dependencies between
# builds; the binary is copied out because the target mount is not part of
# the layer.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/build/target \
    cargo build --release --locked \
    && install -m 0755 target/release/suitgraph /usr/local/bin/suitgraph

FROM debian:bookworm-slim
# SQLite is compiled into the binary and the household ontology and the
# migrations are embedded in it, so the runtime needs nothing but libc.
RUN useradd --system --uid 10001 --user-group --home-dir /data --shell /usr/sbin/nologin suitgraph \
    && mkdir -p /data \
    && chown suitgraph:suitgraph /data
COPY --from=builder /usr/local/bin/suitgraph /usr/local/bin/suitgraph
USER suitgraph
WORKDIR /data
VOLUME /data
ENV SUITGRAPH_DATABASE=/data/suitgraph.db \
    SUITGRAPH_LISTEN=0.0.0.0:8080
EXPOSE 8080
# SIGTERM (docker stop) shuts down gracefully: in-flight requests finish and
# the database is closed cleanly.
STOPSIGNAL SIGTERM
ENTRYPOINT ["suitgraph", "serve"]
