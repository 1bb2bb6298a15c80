#!/usr/bin/env bash
# Runs every test of the workspace. Installs what the tests need first:
# a local Python venv (.venv) for the ground-station interop tests, when they exist.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ -f scripts/requirements.txt ]; then
  if [ ! -x .venv/bin/python ] || ! cmp -s scripts/requirements.txt .venv/.requirements; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check -r scripts/requirements.txt
    cp scripts/requirements.txt .venv/.requirements
  fi
  export CFBS_PYTHON="$PWD/.venv/bin/python"
  # The cfbs dialect for pymavlink (MAVLink 2), regenerated from the same XML the Rust side
  # builds from: `mavutil.mavlink_connection(..., dialect="cfbs")` with MAVLINK20=1.
  dialects="$(.venv/bin/python -c 'import os, pymavlink; print(os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20"))')"
  .venv/bin/python .venv/bin/mavgen.py --lang=Python3 --wire-protocol=2.0 \
    -o "$dialects/cfbs.py" sim-bridge/message_definitions/cfbs.xml > /dev/null
fi

cargo test --workspace --all-targets "$@"
# doc tests are not part of --all-targets
cargo test --workspace --doc "$@"
