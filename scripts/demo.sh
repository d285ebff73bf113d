#!/usr/bin/env bash
# The main job: set up, then reproduce the paper's interactions, figures, FMUs and analyses.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec .venv/bin/cpgblocks demo --out "${1:-out}"
