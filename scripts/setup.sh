#!/usr/bin/env bash
# One set-up for every entry point (make demo, make test, CI, the Dockerfile):
#   1. Debian packages from scripts/apt-packages.txt (installed when root, else the exact command is printed)
#   2. Python 3.12 located explicitly (scripts/find-python), uv brought in if missing
#   3. .venv from the committed uv.lock: uv sync --frozen, never downloading an interpreter
set -euo pipefail
cd "$(dirname "$0")/.."
export UV_PYTHON_DOWNLOADS=never

missing=()
while read -r pkg; do
  case "$pkg" in '# --- tests only'*) [ -n "${SETUP_SKIP_TEST_PACKAGES:-}" ] && break ;; esac
  case "$pkg" in ''|'#'*) continue ;; esac
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done < scripts/apt-packages.txt
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing ${missing[*]}" >&2
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: missing Debian packages (the paper stage needs them); run:" >&2
    echo "  sudo apt-get install -y --no-install-recommends ${missing[*]}" >&2
  fi
fi

PY=$(scripts/find-python)
UV=$(command -v uv || true)
if [ -z "$UV" ]; then
  UV=.tools/uv/bin/uv
  if [ ! -x "$UV" ]; then
    echo "setup: installing uv into .tools/uv" >&2
    "$PY" -m pip install --quiet --disable-pip-version-check --target .tools/uv "uv>=0.13,<0.14"
  fi
  export PYTHONPATH=".tools/uv${PYTHONPATH:+:$PYTHONPATH}"
fi
"$UV" sync --frozen --compile-bytecode --python "$PY" --quiet
echo "setup: .venv ready ($(.venv/bin/python --version), $("$UV" --version))" >&2
