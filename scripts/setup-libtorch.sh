#!/usr/bin/env bash
# Installs libtorch for tch 0.26 (PyTorch 2.13.0, from the PyPI `torch` wheel) into the
# project-local virtual environment .venv, idempotently, and points `.venv/libtorch` at it.
# `.cargo/config.toml` sets LIBTORCH to that link, so plain `cargo build/test/run` need
# nothing exported. The wheel is the CUDA build: it runs on CPU-only machines too, and
# `--device cuda` uses a GPU where one is present.
set -euo pipefail
cd "$(dirname "$0")/.."

torch_version=2.13.0
venv=.venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
installed=$("$venv/bin/python" -c 'import importlib.metadata as m; print(m.version("torch"))' 2>/dev/null || true)
if [ "$installed" != "$torch_version" ]; then
  echo "setup-libtorch: installing torch==$torch_version into $venv (about 2.7 GB, once)" >&2
  "$venv/bin/pip" install --quiet --disable-pip-version-check "torch==$torch_version"
fi
torch_dir=$("$venv/bin/python" -c 'import importlib.util, os; print(os.path.relpath(os.path.dirname(importlib.util.find_spec("torch").origin), ".venv"))')
if [ ! -f "$venv/$torch_dir/lib/libtorch_cpu.so" ]; then
  echo "setup-libtorch: $venv/$torch_dir/lib/libtorch_cpu.so is missing: the torch install is broken; delete $venv and rerun" >&2
  exit 1
fi
# A stable path that does not depend on the Python version (relative, so the checkout can move).
ln -sfn "$torch_dir" "$venv/libtorch"
