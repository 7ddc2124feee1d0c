#!/usr/bin/env bash
# Install mares-ea with its test extras and run every check: formatting and lints (Rust and
# Python), the Rust tests and benchmark smoke runs, the type-stub check and pytest.
# Run from anywhere; uses the active python3 (a virtual environment is recommended).
set -euo pipefail
cd "$(dirname "$0")/.."

# A dev-profile extension (dependencies optimised, see Cargo.toml) builds much faster than
# the release/LTO wheel; tests never time anything, so its speed does not matter here.
MATURIN_PEP517_ARGS="--profile dev" python3 -m pip install --quiet --editable ".[test]"

cargo fmt --all --check
cargo clippy --workspace --all-targets --quiet -- -D warnings
cargo test --quiet
# Benchmarks are never timed in the test suite; this runs each one once to prove it works.
cargo test --benches --quiet

python3 -m ruff check python tests benches examples scripts
python3 -m ruff format --check python tests benches examples scripts
python3 -m mypy.stubtest mares_ea._core --concise
python3 -m pytest -q
