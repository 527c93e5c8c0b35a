# Two commands set up everything on a fresh Debian machine:
#   make run           builds and runs the service on the embedded SQLite default
#   make test          builds and passes the tests
# and a third runs it on PostgreSQL:
#   make run-postgres  builds, starts (or reuses) a throwaway PostgreSQL server in
#                      target/pg-dev on 127.0.0.1:55432, and runs the service on it;
#                      `make stop-postgres` stops that server (its data stays)
# All install the system packages they need (cmake, libclang, postgresql) when missing.

CARGO ?= cargo
export CMAKE_C_COMPILER_LAUNCHER := $(shell command -v ccache >/dev/null 2>&1 && echo ccache)
export CMAKE_CXX_COMPILER_LAUNCHER := $(shell command -v ccache >/dev/null 2>&1 && echo ccache)

# Absolute: PostgreSQL resolves its socket folder (-k DIR) from inside its data folder.
PG_DEV_DIR ?= $(CURDIR)/target/pg-dev
PG_DEV_PORT ?= 55432

.PHONY: deps build run run-postgres stop-postgres test lint bench

deps:
	@bash scripts/install-deps.sh

build: deps
	$(CARGO) build --release --locked

run: build
	$(CARGO) run --release --locked -- serve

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
	$(CARGO) run --release --locked -- serve --database-url "$$(bash scripts/pg-throwaway.sh url $(PG_DEV_DIR))"

stop-postgres:
	bash scripts/pg-throwaway.sh stop $(PG_DEV_DIR)

test: deps
	$(CARGO) test --release --locked

lint: deps
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --locked --all-targets -- -D warnings

bench: deps
	$(CARGO) bench --bench solve
