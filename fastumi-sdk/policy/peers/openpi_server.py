"""A policy server speaking the openpi websocket protocol, for interop tests.

Encoding is openpi-client's own `msgpack_numpy` (PyPI `openpi-client`), so what it accepts
and sends is what real openpi servers and clients accept and send. Protocol as openpi's
`websocket_policy_server.py` behaves: metadata first, then one reply per observation; on
any exception the traceback goes out as a text frame and the connection closes with 1011.

Modes:
  chunk  answers `actions` = the observed state repeated `--horizon` times, column 0 moved
         by `--step` per row (a chunk the test can predict); also checks the image, when
         one is sent, is uint8 224x224x3.
  error  raises on every observation (the error path).
Prints the port it listens on (127.0.0.1, ephemeral) on the first line of stdout.
"""

import argparse
import asyncio
import traceback

import numpy as np
from openpi_client import msgpack_numpy

try:  # websockets >= 13
    from websockets.asyncio.server import serve
except ImportError:  # older releases
    from websockets import serve
from websockets.exceptions import ConnectionClosed


def answer(obs, args):
    if args.mode == "error":
        raise ValueError("the test server refuses every observation")
    state = obs[args.state_key]
    if not isinstance(state, np.ndarray):
        raise TypeError(f"{args.state_key} decoded as {type(state).__name__}, not an ndarray")
    image = obs.get(args.image_key)
    if image is not None:
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (224, 224, 3):
            raise TypeError(f"bad image: {type(image).__name__} {getattr(image, 'dtype', None)} {getattr(image, 'shape', None)}")
    actions = np.repeat(state.astype(np.float32)[None, :], args.horizon, axis=0)
    actions[:, 0] += np.arange(args.horizon, dtype=np.float32) * np.float32(args.step)
    return {"actions": actions, "server_timing": {"infer_ms": 0.0}}


async def main():
    p = argparse.ArgumentParser()
    p.add_argument("--mode", choices=["chunk", "error"], default="chunk")
    p.add_argument("--horizon", type=int, default=5)
    p.add_argument("--step", type=float, default=0.01)
    p.add_argument("--state-key", default="observation/state")
    p.add_argument("--image-key", default="observation/image")
    args = p.parse_args()
    packer = msgpack_numpy.Packer()

    async def handle(ws, *_path):
        await ws.send(packer.pack({"server": "fastumi-interop", "horizon": args.horizon}))
        while True:
            try:
                message = await ws.recv()
            except ConnectionClosed:
                return
            try:
                reply = answer(msgpack_numpy.unpackb(message), args)
                await ws.send(packer.pack(reply))
            except ConnectionClosed:
                return
            except Exception:
                await ws.send(traceback.format_exc())
                await ws.close(code=1011, reason="Internal server error")
                return

    async with serve(handle, "127.0.0.1", 0, compression=None, max_size=None) as server:
        port = next(iter(server.sockets)).getsockname()[1]
        print(port, flush=True)
        await asyncio.Future()


if __name__ == "__main__":
    asyncio.run(main())
