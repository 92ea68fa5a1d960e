#!/usr/bin/env bash
# Rewrite environment.lock from the project's virtual environment (after adding a package):
# $L4V_VENV, as tools/venv.sh uses it, else .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${L4V_VENV:-.venv}"
head -5 environment.lock > environment.lock.tmp
"$VENV/bin/pip" freeze --exclude-editable | grep -v '^-e ' >> environment.lock.tmp
echo "setuptools==$("$VENV/bin/python" -c 'import setuptools; print(setuptools.__version__)')" >> environment.lock.tmp
mv environment.lock.tmp environment.lock
