#!/usr/bin/env bash
# The test suite. Installs into ./.venv on first use, and again whenever pyproject.toml
# changes: the core, the LLM SDKs, the MuJoCo extra and the ROS 2 Jazzy wheels with
# colcon (tests/test_ros.py builds ros_ws with colcon in its session fixture).
# Extra arguments go to pytest; LIMEN_TEST_WORKERS=1 runs one process.
set -euo pipefail
cd "$(dirname "$0")"
stamp=.venv/.installed-$(sha1sum pyproject.toml | cut -c1-12)
if [ ! -f "$stamp" ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e ".[test,ros,mujoco]"
  rm -f .venv/.installed-*
  touch "$stamp"
fi
# Candidates are traced behind bubblewrap (limen/safety/wall.py): Debian's package.
if ! command -v bwrap >/dev/null && [ "$(id -u)" = 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq bubblewrap
fi
# tests/test_report.py opens the HTML report in headless Chromium (Debian's package).
if ! command -v chromium >/dev/null && [ "$(id -u)" = 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium
fi
# Most tests hold one core (XLA compiles on one thread): one pytest process per core, up
# to 4 (each test's workers take 1-2 GB), a whole file each so module fixtures build once.
# The 15 slowest tests are listed at the end (where the ~20-minute budget goes).
workers=${LIMEN_TEST_WORKERS:-$(( $(nproc) < 4 ? $(nproc) : 4 ))}
exec .venv/bin/python -m pytest -q --timeout 900 -n "$workers" --dist loadfile --durations 15 "$@"
