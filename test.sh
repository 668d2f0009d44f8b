#!/usr/bin/env bash
# The test suite. Installs into ./.venv on first use. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")"
if [ ! -x .venv/bin/pytest ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e ".[test,ros]"
fi
exec .venv/bin/python -m pytest -q --timeout 900 "$@"
