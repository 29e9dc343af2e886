# Sourced by scripts/test.sh and the bench scripts: makes the independent Python peers
# (scripts/test-requirements.txt) available and exports TRAV_PYTHON, the interpreter
# that has them — a virtual environment under target/ (PEP 668-safe) unless TRAV_PYTHON
# is already set.
if [ -z "${TRAV_PYTHON:-}" ]; then
  if ! command -v python3 > /dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq python3 python3-venv > /dev/null
  fi
  if [ ! -x target/peers-venv/bin/python ]; then
    python3 -m venv target/peers-venv
  fi
  TRAV_PYTHON="$PWD/target/peers-venv/bin/python"
fi
export TRAV_PYTHON
# One retry: a registry hiccup or a full pip cache should not fail the whole suite.
pip_install() {
  "$TRAV_PYTHON" -m pip install --quiet --disable-pip-version-check --no-cache-dir "$@"
}
pip_install -r scripts/test-requirements.txt || { sleep 10; pip_install -r scripts/test-requirements.txt; }
