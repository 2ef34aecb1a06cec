#!/usr/bin/env bash
# Best effort: a virtual environment at target/python-readers with the Python tools that
# tests/export.rs reads Lodestar's files with (sarracen, yt, plonk; versions as run here).
# Prints the interpreter's path when they all import, nothing otherwise (no network, no
# python3-venv): the test then skips them. Never fails.
venv=target/python-readers
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import sarracen, yt, plonk" 2>/dev/null; then
  rm -rf "$venv"
  timeout 600 python3 -m venv "$venv" >/dev/null 2>&1 &&
    timeout 600 "$venv/bin/pip" install -q --disable-pip-version-check \
      sarracen==1.4.1 scikit-learn==1.9.1 yt==4.4.3 plonk==0.7.4 >/dev/null 2>&1
fi
if "$venv/bin/python" -c "import sarracen, yt, plonk" 2>/dev/null; then
  echo "$PWD/$venv/bin/python"
fi
exit 0
