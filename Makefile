# Two entry points for newcomers: `make demo` and `make test`.
CARGO ?= cargo
OUT ?= out

.PHONY: all build demo test bench clean

all: build

build:
	$(CARGO) build --release

# Open-loop demo: a boom/arm/bucket command sequence through the full hydraulic plant,
# written as CSV and SVG and summarised on the terminal.
demo: build
	@mkdir -p $(OUT)
	./target/release/excavator simulate --commands examples/demo_commands.csv --out $(OUT)/demo.csv --plot $(OUT)/demo.svg --summary

# Every test (Rust workspace, release profile so physics tests run optimised).
test:
	$(CARGO) test --release --workspace

bench:
	./target/release/excavator bench plant

clean:
	$(CARGO) clean
	rm -rf $(OUT)
