#!/usr/bin/env bash
# The whole test suite: installs the Python readers the tests use, builds, and tests.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -r scripts/requirements-test.txt
cargo build --locked -p sayzen --bins
cargo test --locked --workspace
