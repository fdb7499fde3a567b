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
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
      -r "$ROOT/scripts/requirements.lock" 2> >(grep -v "^WARNING: Location" >&2)
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
      -e "$ROOT/ros_pkg" 2> >(grep -v -e "^WARNING: Location" -e "^ *!!" >&2)
  echo "$want" > "$VENV/.brake_squeal_deps"
fi
if [ -x "$ROOT/scripts/build_msgs" ]; then
  "$ROOT/scripts/build_msgs" "$VENV"
fi
export PATH="$VENV/bin:$PATH"
