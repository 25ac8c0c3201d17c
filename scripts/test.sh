#!/usr/bin/env bash
# The test command of README.md: sets up what the tests need, then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
# The pydelatin peer (PyPI) for the comparison tests, in .venv.
scripts/setup-python.sh >/dev/null
cargo test --workspace --release "$@"
