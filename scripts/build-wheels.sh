#!/usr/bin/env bash
# Build the release artefacts into OUTDIR: a manylinux2014 (glibc 2.17) abi3 wheel per Linux
# target this toolchain has (x86_64 always, aarch64 when its Rust standard library is
# installed) and an sdist. The wheels need no Rust to install; the sdist builds from source.
#
#   bash scripts/build-wheels.sh OUTDIR
#
# Linking goes through zig (`maturin --zig`, ziglang from PyPI): it links against glibc 2.17
# symbol versions on any host, so no manylinux container is needed. maturin and zig live in
# a build venv of their own ($MARES_EA_BUILD_VENV, default .build-venv in the repository), so
# the user's environment is not touched. The release profile (fat LTO) takes several minutes
# on 2 cores; its target directory is the repository's target/, reused by later runs.
set -euo pipefail

if [ $# -ne 1 ]; then
    echo "usage: $0 OUTDIR" >&2
    exit 2
fi
mkdir -p "$1"
out="$(cd "$1" && pwd)"
cd "$(dirname "$0")/.."

venv="${MARES_EA_BUILD_VENV:-$PWD/.build-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet "maturin>=1.9,<2" "ziglang>=0.13,<1" "auditwheel>=6"
# maturin finds zig through the ziglang module of the Python that runs it.
export PATH="$venv/bin:$PATH"

targets=(x86_64-unknown-linux-gnu)
if rustup target list --installed 2>/dev/null | grep -qx aarch64-unknown-linux-gnu; then
    targets+=(aarch64-unknown-linux-gnu)
else
    echo "build-wheels: no aarch64 wheel: 'rustup target add aarch64-unknown-linux-gnu' first" >&2
fi

for target in "${targets[@]}"; do
    # --compatibility makes maturin refuse a wheel that needs a newer glibc than 2.17.
    maturin build --release --zig --target "$target" --compatibility manylinux2014 --out "$out"
done
maturin sdist --out "$out"

for wheel in "$out"/*.whl; do
    auditwheel show "$wheel"
done
ls -l "$out"
