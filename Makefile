# Two commands set up everything on a fresh Debian machine:
#   make run           builds and runs the service on the embedded SQLite default
#   make test          builds and passes the tests
# and a third runs it on PostgreSQL:
#   make run-postgres  builds, starts (or reuses) a throwaway PostgreSQL server in
#                      target/pg-dev on 127.0.0.1:55432, and runs the service on it;
#                      `make stop-postgres` stops that server (its data stays)
# All install the system packages they need (cmake, libclang, postgresql) when missing.

CARGO ?= cargo
# Cargo with ccache as HiGHS's compiler launcher once `deps` has installed it. Decided
# in each recipe, not when make reads this file: then a first `make test` on a fresh
# machine decided before install-deps had installed ccache, `make run` after it decided
# with ccache, and cargo rebuilt HiGHS for the changed environment. Now every target
# builds in the same environment and reuses the others' build.
CARGO_CCACHE = if command -v ccache >/dev/null 2>&1; then \
	  export CMAKE_C_COMPILER_LAUNCHER=ccache CMAKE_CXX_COMPILER_LAUNCHER=ccache; fi; $(CARGO)

# Absolute: PostgreSQL resolves its socket folder (-k DIR) from inside its data folder.
PG_DEV_DIR ?= $(CURDIR)/target/pg-dev
PG_DEV_PORT ?= 55432

.PHONY: deps build run run-postgres stop-postgres test lint bench

deps:
	@bash scripts/install-deps.sh

# The binary is built as `cargo test` builds it (with the test crates), not by `cargo
# build`: the tests' dev-dependencies change the features of the build tools that HiGHS's
# bindings are made with (bindgen's syn, regex, …), so a plain `cargo build` after `make
# test` would rebuild HiGHS, and `make test` after `make run` again.
build: deps
	$(CARGO_CCACHE) test --release --locked --no-run

run: build
	./target/release/amr-planner serve

# Reuses the server when its postmaster still runs; otherwise (re)starts it on the same
# data (initdb only the first time). Its data stays in $(PG_DEV_DIR) across runs.
run-postgres: build
	@pid=$$(head -n 1 $(PG_DEV_DIR)/data/postmaster.pid 2>/dev/null || true); \
	if [ -n "$$pid" ] && kill -0 "$$pid" 2>/dev/null; then \
	  echo "reusing the PostgreSQL server in $(PG_DEV_DIR) (pid $$pid)"; \
	else \
	  bash scripts/pg-throwaway.sh start $(PG_DEV_DIR) $(PG_DEV_PORT) >/dev/null && \
	  echo "started a PostgreSQL server in $(PG_DEV_DIR) on 127.0.0.1:$(PG_DEV_PORT)"; \
	fi
	./target/release/amr-planner serve --database-url "$$(bash scripts/pg-throwaway.sh url $(PG_DEV_DIR))"

stop-postgres:
	bash scripts/pg-throwaway.sh stop $(PG_DEV_DIR)

test: deps
	$(CARGO_CCACHE) test --release --locked

lint: deps
	$(CARGO) fmt --all -- --check
	$(CARGO_CCACHE) clippy --release --locked --all-targets -- -D warnings

bench: deps
	$(CARGO_CCACHE) bench --bench solve
