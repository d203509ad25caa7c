#!/bin/sh
# Run a program that loads pythonfmu FMUs with the Python runtime they need:
#
#   python_env.sh PYTHON PROGRAM [ARGS...]
#
# PYTHON is the interpreter whose libpython and packages (numpy) the FMUs are to use, e.g.
# .venv/bin/python.  pythonfmu's binary does not link libpython, so the host process must
# preload it; PYTHONHOME finds the standard library and PYTHONPATH the packages (a venv's).
# No OPENBLAS_NUM_THREADS is needed: the FMUs set it themselves before numpy loads.
set -eu
py=$1
shift
LD_PRELOAD=$("$py" -c 'import os, sysconfig as s; print(os.path.join(s.get_config_var("LIBDIR"), s.get_config_var("INSTSONAME")))')
PYTHONHOME=$("$py" -c 'import sys; print(sys.base_prefix)')
PYTHONPATH=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
export LD_PRELOAD PYTHONHOME PYTHONPATH
exec "$@"
