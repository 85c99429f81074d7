# Two entry points for newcomers: `make demo` and `make test`.
CARGO ?= cargo
OUT ?= out
PYTHON ?= python3
VENV ?= .venv

.PHONY: all build demo open-loop-demo test bench bench-python clean venv

all: build

build:
	$(CARGO) build --release

# The main job, end to end: start a server, train a residual policy on top of TDCSA-ISS
# over zenoh, compare it with the baseline on training and held-out scenarios, write
# out/compare.{svg,csv}, out/residual_policy.npz and out/demo_frame.png, stop the server.
demo: build $(VENV)/.installed
	$(VENV)/bin/python -m excavator_gym.demo --bin ./target/release/excavator --out $(OUT)

# Open-loop plant demo: a boom/arm/bucket command sequence through the full hydraulic
# plant, written as CSV and SVG and summarised on the terminal.
open-loop-demo: build
	@mkdir -p $(OUT)
	./target/release/excavator simulate --commands examples/demo_commands.csv --out $(OUT)/demo.csv --plot $(OUT)/demo.svg --summary

# The Python client in a project-local virtual environment (nothing installed by hand).
$(VENV)/.installed: python_client/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e 'python_client[test]'
	touch $@

venv: $(VENV)/.installed

# Every test: the Rust workspace (release profile, so physics tests run optimised), then
# the Python client's tests.
test: $(VENV)/.installed
	$(CARGO) test --release --workspace
	$(VENV)/bin/python -m pytest -q python_client/tests

bench: build
	./target/release/excavator bench plant

# Client throughput against a server started for the run, next to Pendulum-v1.
bench-python: build $(VENV)/.installed
	./target/release/excavator serve --listen tcp/127.0.0.1:7449 --server-id bench 2>$(OUT)/bench-server.log & pid=$$!; sleep 1; \
	$(VENV)/bin/python -m excavator_gym.bench --endpoint tcp/127.0.0.1:7449 --server-id bench; rc=$$?; kill $$pid; exit $$rc

clean:
	$(CARGO) clean
	rm -rf $(OUT) $(VENV)
