"""Serve franka-sim on loopback for the fastumi-franka tests and benchmark.

franka-sim's own command line binds every interface and fixes the gripper port at 1338, so
this launcher goes through its Python API instead: FrankaSimServer(host="127.0.0.1", ...)
with the gripper server's port set before start(). SIGTERM stops it cleanly.

Usage: python serve.py PORT GRIPPER_PORT [--enforce-motion-limits] [--enforce-comm-constraints]
       [--gripper-object-width=W]  (an object of W metres between the fingers)
Needs $FR3_MJCF (a local MJCF such as fr3_meshless.xml next to this file) to run offline.
"""

import logging
import signal
import sys

from franka_sim import FrankaSimServer


def main() -> int:
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    port, gripper_port = int(sys.argv[1]), int(sys.argv[2])
    flags = set(sys.argv[3:])
    object_width = None
    for f in flags:
        if f.startswith("--gripper-object-width="):
            object_width = float(f.split("=", 1)[1])
    logging.basicConfig(level=logging.INFO, format="franka-sim %(levelname)s %(name)s: %(message)s")
    server = FrankaSimServer(
        host="127.0.0.1",
        port=port,
        enforce_motion_limits="--enforce-motion-limits" in flags,
        enforce_comm_constraints="--enforce-comm-constraints" in flags,
        gripper_object_width=object_width,
    )
    if server.gripper_server is not None:
        server.gripper_server.port = gripper_port

    def on_term(_signum, _frame):
        server.stop()
        sys.exit(0)

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    print(f"franka-sim serving 127.0.0.1:{port} (gripper {gripper_port})", flush=True)
    server.start()
    return 0


if __name__ == "__main__":
    sys.exit(main())
