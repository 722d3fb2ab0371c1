# Sourced by the tools/ scripts: create or reuse the project's virtual environment in .venv and
# install the project (editable) with its test extras, at the exact versions of constraints.txt
# (tools/lock writes it; the Dockerfile installs the image from it too), when pyproject.toml or
# constraints.txt changed since last time.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SWARM_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "tools: creating virtual environment in $VENV" >&2
  "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.swarm-installed"
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ] \
    || [ "$ROOT/constraints.txt" -nt "$STAMP" ]; then
  echo "tools: installing swarm and its dependencies into $VENV" >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -c "$ROOT/constraints.txt" \
    -e "$ROOT[test]" >&2
  touch "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
export MPLBACKEND=Agg
cd "$ROOT"
