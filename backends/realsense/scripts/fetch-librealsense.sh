#!/usr/bin/env bash
# Makes librealsense 2.53.1 (the last release that drives a T265) loadable by a process
# without Python, from the PyPI wheel pyrealsense2==2.53.1.4623, whose extension module holds
# the whole C API statically. Prints the library's path last; export it as
# FASTUMI_LIBREALSENSE. Needs python3 with pip; the library needs libusb-1.0.so.0 and
# libudev.so.1 at run time (Debian: apt-get install libusb-1.0-0).
#
# Usage: fetch-librealsense.sh DEST_DIR
set -euo pipefail
dest=${1:?usage: fetch-librealsense.sh DEST_DIR}
here=$(cd "$(dirname "$0")" && pwd)
wheel_name=pyrealsense2-2.53.1.4623-cp310-cp310-manylinux1_x86_64.whl
wheel_sha256=f30aaa13460dec96a78a3df7975274cd2f3dcc66b4c8149cae4f3c7da0f9fb8f
member=pyrealsense2/pyrealsense2.cpython-310-x86_64-linux-gnu.so
out="$dest/librealsense2-2.53.1.so"
mkdir -p "$dest"
if [ ! -f "$out" ]; then
    if [ ! -f "$dest/$wheel_name" ]; then
        python3 -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
            --python-version 3.10 --platform manylinux1_x86_64 -d "$dest" pyrealsense2==2.53.1.4623 >&2
    fi
    echo "$wheel_sha256  $dest/$wheel_name" | sha256sum -c --quiet - >&2
    python3 - "$dest/$wheel_name" "$member" "$dest/pyrealsense2-module.so" <<'PY'
import sys, zipfile
wheel, member, out = sys.argv[1:]
with zipfile.ZipFile(wheel) as z, open(out, "wb") as f:
    f.write(z.read(member))
PY
    python3 "$here/weaken_python_imports.py" "$dest/pyrealsense2-module.so" "$out.tmp" >&2
    rm -f "$dest/pyrealsense2-module.so"
    mv "$out.tmp" "$out"
fi
echo "$out"
