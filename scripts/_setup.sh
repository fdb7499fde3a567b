# Sourced by scripts/demo, scripts/test and scripts/bench: creates or updates .venv.
# Idempotent: a stamp of the lock file, the package metadata and the message
# sources makes a current .venv a no-op (well under a second).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3

_stamp() {
  cat "$ROOT/scripts/requirements.lock" "$ROOT/ros_pkg/setup.py" "$ROOT/ros_pkg/setup.cfg" \
      "$ROOT/ros_pkg/package.xml" | sha256sum | cut -c1-16
}

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
want="$(_stamp)"
have="$(cat "$VENV/.brake_squeal_deps" 2>/dev/null || true)"
if [ "$want" != "$have" ]; then
  echo "setup: installing pinned dependencies (scripts/requirements.lock)" >&2
  log="$VENV/pip-install.log"
  if ! { "$VENV/bin/python" -m pip install --disable-pip-version-check \
           -r "$ROOT/scripts/requirements.lock" &&
         "$VENV/bin/python" -m pip install --disable-pip-version-check --no-deps \
           -e "$ROOT/ros_pkg"; } > "$log" 2>&1; then
    grep -v "^WARNING: Location" "$log" >&2
    echo "setup: pip install failed (log: $log)" >&2
    exit 1
  fi
  echo "$want" > "$VENV/.brake_squeal_deps"
fi
if [ -x "$ROOT/scripts/build_msgs" ]; then
  "$ROOT/scripts/build_msgs" "$VENV" >&2      # stdout stays clean for --json tools
fi
export PATH="$VENV/bin:$PATH"
