#!/usr/bin/env bash
# Rewrite environment.lock from the current virtual environment (after adding a package).
set -euo pipefail
cd "$(dirname "$0")/.."
head -5 environment.lock > environment.lock.tmp
.venv/bin/pip freeze --exclude-editable | grep -v '^-e ' >> environment.lock.tmp
echo "setuptools==$(.venv/bin/python -c 'import setuptools; print(setuptools.__version__)')" >> environment.lock.tmp
mv environment.lock.tmp environment.lock
