# Multi-stage build of the amr-planner service.
#   docker build -t amr-planner .
#   docker run -p 8080:8080 -v amr-planner-data:/var/lib/amr-planner amr-planner

# Builder: Rust plus what highs-sys needs to compile HiGHS (cmake, a C++ compiler,
# and libclang for bindgen).
FROM rust:1-slim-bookworm AS builder
RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake make g++ clang libclang-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY src src
COPY migrations migrations
COPY benches benches
COPY examples examples
# The page templates and stylesheet of /ui, compiled into the binary.
COPY templates templates
RUN cargo build --release --locked --bin amr-planner

# Runtime: a slim Debian of the same release (the binary links libstdc++ for HiGHS),
# a non-root user, the database on a volume.
FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl libstdc++6 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --create-home --home-dir /var/lib/amr-planner amr
COPY --from=builder /src/target/release/amr-planner /usr/local/bin/amr-planner
USER amr
WORKDIR /var/lib/amr-planner
VOLUME ["/var/lib/amr-planner"]
ENV AMR_PLANNER_BIND=0.0.0.0:8080 \
    AMR_PLANNER_DATABASE_URL=sqlite:///var/lib/amr-planner/amr-planner.db
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# SIGTERM (docker stop) drains gracefully; give it the shutdown grace period.
STOPSIGNAL SIGTERM
ENTRYPOINT ["amr-planner"]
CMD ["serve"]
