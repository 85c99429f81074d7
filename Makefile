# Two entry points for newcomers: `make demo` and `make test`.
CARGO ?= cargo
OUT ?= out
PYTHON ?= python3
VENV ?= .venv

.PHONY: all build demo test bench clean venv

all: build

build:
	$(CARGO) build --release

# Open-loop demo: a boom/arm/bucket command sequence through the full hydraulic plant,
# written as CSV and SVG and summarised on the terminal.
demo: build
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

bench:
	./target/release/excavator bench plant

clean:
	$(CARGO) clean
	rm -rf $(OUT) $(VENV)
