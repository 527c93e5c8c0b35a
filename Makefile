# Two commands set up everything on a fresh Debian machine:
#   make run    builds and runs the service on the embedded SQLite default
#   make test   builds and passes the tests
# Both install the system packages highs-sys needs (cmake, libclang) when missing.

CARGO ?= cargo
export CMAKE_C_COMPILER_LAUNCHER := $(shell command -v ccache >/dev/null 2>&1 && echo ccache)
export CMAKE_CXX_COMPILER_LAUNCHER := $(shell command -v ccache >/dev/null 2>&1 && echo ccache)

.PHONY: deps build run test lint bench

deps:
	@bash scripts/install-deps.sh

build: deps
	$(CARGO) build --release --locked

run: build
	$(CARGO) run --release --locked -- serve

test: deps
	$(CARGO) test --release --locked

lint: deps
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --locked --all-targets -- -D warnings

bench: deps
	$(CARGO) bench --bench solve
