#!/usr/bin/env python3
# Test policy server for ttvla's tests of ttvla-policy-bridge.
#
# This is a stand-in for openpi's websocket policy server
# (Physical-Intelligence/openpi, src/openpi/serving/websocket_policy_server.py).
# The wire format is openpi's: msgpack_numpy frames over a websocket, with no
# compression and no size limit. On connect the server sends one binary metadata
# frame. After that, each binary observation frame gets one binary action frame
# back, in lockstep. On any error the server sends a text frame holding the
# traceback, then closes with code 1011. A plain HTTP GET /healthz gets 200 "OK\n".
# There is no model behind it: it replies with a fixed, deterministic LIBERO-style
# action chunk. Fault modes (die-after, garbage, slow) let the tests exercise the
# client's error handling.
# It also stands in for a server-side learner: a request carrying the bridge's
# ttvla/* progress fields gets "adapter_version" = reward values received // 8.
#
# It needs only the Debian 12 packages python3-websockets (10.4), python3-msgpack
# (1.0.3) and python3-numpy (1.24).
#
# Usage:
#   openpi_server.py [--host 127.0.0.1] [--port 0] [--action-horizon 10]
#                    [--mode normal|die-after|garbage|slow] [--after 3]
#                    [--slow-s 5] [--log FILE]
#   openpi_server.py --self-test
# At startup it prints exactly one line, "listening on PORT", to stdout.

import argparse
import asyncio
import functools
import http
import logging
import os
import signal
import sys
import time
import traceback

import msgpack
import numpy as np
import websockets

# --------------------------------------------------------------------------
# msgpack_numpy, as in openpi_client/msgpack_numpy.py
# --------------------------------------------------------------------------


def pack_array(obj):
    if (isinstance(obj, (np.ndarray, np.generic))) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"Unsupported dtype: {obj.dtype}")

    if isinstance(obj, np.ndarray):
        return {
            b"__ndarray__": True,
            b"data": obj.tobytes(),
            b"dtype": obj.dtype.str,
            b"shape": obj.shape,
        }

    if isinstance(obj, np.generic):
        return {
            b"__npgeneric__": True,
            b"data": obj.item(),
            b"dtype": obj.dtype.str,
        }

    return obj


def unpack_array(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])

    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])

    return obj


packb = functools.partial(msgpack.packb, default=pack_array)
unpackb = functools.partial(msgpack.unpackb, object_hook=unpack_array)

# --------------------------------------------------------------------------
# Policy
# --------------------------------------------------------------------------

SERVER_NAME = "ttvla-test-policy"
ERROR_REASON = "Internal server error. Traceback included in previous frame."
GARBAGE_FRAME = b"\xc1garbage"  # 0xc1 is never valid msgpack
REWARDS_PER_ADAPTER_UPDATE = 8
DIE_EXIT_CODE = 3

log = logging.getLogger("openpi_server")


def make_actions(horizon):
    """Fixed LIBERO chunk: slow downward motion with the gripper open.

    Row i is [0.01*i, 0, -0.2, 0, 0, 0, -1]. Column 0 holds the row index, so a
    test can tell which row of the chunk the client executed.
    """
    actions = np.zeros((horizon, 7), dtype=np.float64)
    actions[:, 0] = 0.01 * np.arange(horizon, dtype=np.float64)
    actions[:, 2] = -0.2
    actions[:, 6] = -1.0
    return actions


def _check_image(obs, key):
    img = obs[key]
    if not isinstance(img, np.ndarray):
        raise TypeError(f"{key!r} must be an ndarray, got {type(img).__name__}")
    if img.dtype != np.uint8:
        raise TypeError(f"{key!r} must have dtype uint8, got {img.dtype}")
    if img.shape != (224, 224, 3):
        raise ValueError(f"{key!r} must have shape (224, 224, 3), got {img.shape}")


def _check_values(obs, key):
    """The bridge's ttvla/* fields: float64 arrays (one value per forwarded step)."""
    value = obs[key]
    if not isinstance(value, np.ndarray) or value.ndim != 1 or value.dtype.kind != "f":
        raise TypeError(f"{key!r} must be a 1-D float array, got {type(value).__name__}")


def validate_observation(obs):
    if not isinstance(obs, dict):
        raise TypeError(f"observation must be a map, got {type(obs).__name__}")
    for key in ("observation/image", "observation/state", "prompt"):
        if key not in obs:
            raise KeyError(f"observation is missing key {key!r}; keys: {sorted(map(str, obs))}")
    _check_image(obs, "observation/image")
    if "observation/wrist_image" in obs:
        _check_image(obs, "observation/wrist_image")
    state = obs["observation/state"]
    if not isinstance(state, np.ndarray):
        raise TypeError(f"'observation/state' must be an ndarray, got {type(state).__name__}")
    if state.dtype.kind not in ("f", "i", "u"):
        raise TypeError(f"'observation/state' must be numeric, got {state.dtype}")
    if state.shape != (8,):
        raise ValueError(f"'observation/state' must have shape (8,), got {state.shape}")
    if not isinstance(obs["prompt"], str):
        raise TypeError(f"'prompt' must be a str, got {type(obs['prompt']).__name__}")
    for key in ("ttvla/progress", "ttvla/reward", "ttvla/previous_progress", "ttvla/previous_reward"):
        if key in obs:
            _check_values(obs, key)


class TestPolicyServer:
    """Counters are shared by all connections of the process."""

    def __init__(self, action_horizon=10, mode="normal", after=3, slow_s=5.0):
        self.action_horizon = action_horizon
        self.mode = mode
        self.after = after
        self.slow_s = slow_s
        self.metadata = {"server": SERVER_NAME, "action_horizon": action_horizon}
        self.good_answers = 0  # valid action replies sent
        self.rewards_seen = 0  # reward values received in "ttvla/reward"
        self.garbage_sent = False

    def infer(self, obs):
        validate_observation(obs)
        start = time.monotonic()
        reply = {"actions": make_actions(self.action_horizon)}
        for key in ("ttvla/reward", "ttvla/previous_reward"):
            if key in obs:
                self.rewards_seen += len(obs[key])
        for prefix in ("ttvla/", "ttvla/previous_"):
            if prefix + "reward" in obs and len(obs[prefix + "reward"]) != len(obs[prefix + "reward_steps"]):
                raise ValueError(f"{prefix}reward and {prefix}reward_steps differ in length")
        reply["policy_timing"] = {"infer_ms": (time.monotonic() - start) * 1000}
        if "ttvla/progress" in obs or "ttvla/reward" in obs:
            reply["adapter_version"] = int(self.rewards_seen // REWARDS_PER_ADAPTER_UPDATE)
        return reply

    async def handler(self, websocket, *args):
        # websockets 10.4 passes (websocket) or (websocket, path); the path is ignored.
        peer = websocket.remote_address
        log.info("connection from %s", peer)
        try:
            await websocket.send(packb(self.metadata))
        except websockets.exceptions.ConnectionClosed:
            log.info("connection from %s closed before metadata", peer)
            return

        prev_total_time = None
        while True:
            try:
                data = await websocket.recv()
            except websockets.exceptions.ConnectionClosed:
                log.info("connection from %s closed", peer)
                return

            try:
                start_time = time.monotonic()

                if self.mode == "die-after" and self.good_answers >= self.after:
                    log.info("die-after: exiting before answering request %d", self.good_answers + 1)
                    os._exit(DIE_EXIT_CODE)

                obs = unpackb(data)
                infer_start = time.monotonic()
                reply = self.infer(obs)
                infer_ms = (time.monotonic() - infer_start) * 1000

                reply = {
                    "actions": reply["actions"],
                    "policy_timing": reply["policy_timing"],
                    "server_timing": {"infer_ms": infer_ms},
                    **{k: v for k, v in reply.items() if k not in ("actions", "policy_timing")},
                }
                if prev_total_time is not None:
                    reply["server_timing"]["prev_total_ms"] = prev_total_time * 1000

                if self.mode == "slow" and self.good_answers >= self.after:
                    log.info("slow: sleeping %.3f s before reply", self.slow_s)
                    await asyncio.sleep(self.slow_s)

                if self.mode == "garbage" and self.good_answers >= self.after and not self.garbage_sent:
                    self.garbage_sent = True
                    log.info("garbage: sending an invalid binary frame")
                    await websocket.send(GARBAGE_FRAME)
                    prev_total_time = time.monotonic() - start_time
                    continue

                await websocket.send(packb(reply))
                self.good_answers += 1
                prev_total_time = time.monotonic() - start_time
                log.info("answered request %d", self.good_answers)

                if self.mode == "die-after" and self.good_answers >= self.after:
                    # Let the reply leave the process, then die without any close handshake.
                    transport = websocket.transport
                    for _ in range(200):
                        if transport is None or transport.get_write_buffer_size() == 0:
                            break
                        await asyncio.sleep(0.005)
                    log.info("die-after: exiting after %d answers", self.good_answers)
                    os._exit(DIE_EXIT_CODE)

            except websockets.exceptions.ConnectionClosed:
                log.info("connection from %s closed", peer)
                return
            except Exception:
                # Same error path as openpi: traceback as a text frame, then close 1011.
                tb = traceback.format_exc()
                log.warning("error on connection from %s: %s", peer, tb.strip().splitlines()[-1])
                log.info("traceback:\n%s", tb)
                try:
                    await websocket.send(tb)
                    await websocket.close(code=1011, reason=ERROR_REASON)
                except websockets.exceptions.ConnectionClosed:
                    pass
                return


async def health_check(path, request_headers):
    if path == "/healthz":
        return http.HTTPStatus.OK, [], b"OK\n"
    return None


async def start_server(policy, host, port):
    server = await websockets.serve(
        policy.handler,
        host,
        port,
        compression=None,
        max_size=None,
        process_request=health_check,
    )
    actual_port = server.sockets[0].getsockname()[1]
    return server, actual_port


async def serve_forever(args):
    policy = TestPolicyServer(args.action_horizon, args.mode, args.after, args.slow_s)
    server, port = await start_server(policy, args.host, args.port)
    log.info("listening on %s:%d (mode=%s after=%d horizon=%d)", args.host, port, args.mode, args.after, args.action_horizon)
    sys.stdout.write(f"listening on {port}\n")
    sys.stdout.flush()

    loop = asyncio.get_running_loop()
    stop = loop.create_future()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, lambda s=sig: stop.done() or stop.set_result(s))
    sig = await stop
    log.info("signal %d: shutting down", sig)
    server.close()
    await server.wait_closed()
    return 0


# --------------------------------------------------------------------------
# Self-test
# --------------------------------------------------------------------------


def _close_code(exc):
    rcvd = getattr(exc, "rcvd", None)
    if rcvd is not None:
        return rcvd.code, rcvd.reason
    return getattr(exc, "code", None), getattr(exc, "reason", None)


def _observation(with_prompt=True, **extra):
    obs = {
        "observation/image": np.zeros((224, 224, 3), dtype=np.uint8),
        "observation/wrist_image": np.zeros((224, 224, 3), dtype=np.uint8),
        "observation/state": np.arange(8, dtype=np.float64),
    }
    if with_prompt:
        obs["prompt"] = "put the bowl on the plate"
    obs.update(extra)
    return obs


async def _self_test():
    horizon = 10
    policy = TestPolicyServer(action_horizon=horizon)
    server, port = await start_server(policy, "127.0.0.1", 0)
    try:
        # Health check over plain HTTP.
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        await writer.drain()
        response = await asyncio.wait_for(reader.read(), 5)
        writer.close()
        assert response.startswith(b"HTTP/1.1 200"), response
        assert response.endswith(b"\r\n\r\nOK\n"), response

        uri = f"ws://127.0.0.1:{port}"
        async with websockets.connect(uri, compression=None, max_size=None) as ws:
            metadata = await asyncio.wait_for(ws.recv(), 5)
            assert isinstance(metadata, bytes), type(metadata)
            metadata = unpackb(metadata)
            assert metadata == {"server": SERVER_NAME, "action_horizon": horizon}, metadata

            # One good request.
            await ws.send(packb(_observation()))
            reply = await asyncio.wait_for(ws.recv(), 5)
            assert isinstance(reply, bytes), type(reply)
            reply = unpackb(reply)
            assert list(reply) == ["actions", "policy_timing", "server_timing"], list(reply)
            actions = reply["actions"]
            assert isinstance(actions, np.ndarray), type(actions)
            assert actions.shape == (horizon, 7), actions.shape
            assert actions.dtype == np.float64, actions.dtype
            np.testing.assert_array_equal(actions, make_actions(horizon))
            assert actions[3, 0] == 0.01 * 3 and actions[3, 2] == -0.2 and actions[3, 6] == -1.0
            assert isinstance(reply["policy_timing"]["infer_ms"], float), reply
            assert isinstance(reply["server_timing"]["infer_ms"], float), reply

            # Reward stand-in: adapter_version = rewards so far // 8 (one reward per request here).
            for i in range(1, 10):
                fields = {"ttvla/progress": np.array([0.1 * i]), "ttvla/reward": np.array([0.1]),
                          "ttvla/reward_steps": np.array([i], dtype=np.int64)}
                await ws.send(packb(_observation(**fields)))
                reply = unpackb(await asyncio.wait_for(ws.recv(), 5))
                assert reply["adapter_version"] == i // 8, (i, reply.get("adapter_version"))
                assert "prev_total_ms" in reply["server_timing"], reply

            # Missing "prompt": text frame with the traceback, then close 1011.
            await ws.send(packb(_observation(with_prompt=False)))
            text = await asyncio.wait_for(ws.recv(), 5)
            assert isinstance(text, str), type(text)
            assert "Traceback" in text and "prompt" in text, text
            try:
                extra = await asyncio.wait_for(ws.recv(), 5)
            except websockets.exceptions.ConnectionClosed as exc:
                code, reason = _close_code(exc)
                assert code == 1011, code
                assert reason == ERROR_REASON, reason
            else:
                raise AssertionError(f"expected close 1011, got frame {extra!r}")
    finally:
        server.close()
        await server.wait_closed()


def self_test():
    try:
        asyncio.run(asyncio.wait_for(_self_test(), 60))
    except Exception:
        traceback.print_exc()
        print("self-test FAILED", flush=True)
        return 1
    print("self-test ok", flush=True)
    return 0


# --------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------


def main(argv=None):
    parser = argparse.ArgumentParser(description="openpi-protocol test policy server")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0, help="0 picks a free port")
    parser.add_argument("--action-horizon", type=int, default=10)
    parser.add_argument("--mode", choices=("normal", "die-after", "garbage", "slow"), default="normal")
    parser.add_argument("--after", type=int, default=3, help="good answers before the fault mode starts")
    parser.add_argument("--slow-s", type=float, default=5.0, help="delay per reply in slow mode")
    parser.add_argument("--log", metavar="FILE", help="write a log to FILE")
    parser.add_argument("--self-test", action="store_true", help="run a built-in check and exit")
    args = parser.parse_args(argv)

    if args.action_horizon < 1:
        parser.error("--action-horizon must be >= 1")
    if args.after < 0:
        parser.error("--after must be >= 0")

    if args.log:
        logging.basicConfig(
            filename=args.log,
            level=logging.INFO,
            format="%(asctime)s %(name)s %(levelname)s %(message)s",
        )
    else:
        logging.basicConfig(stream=sys.stderr, level=logging.WARNING, format="%(name)s %(levelname)s %(message)s")

    if args.self_test:
        if not args.log:
            logging.getLogger().setLevel(logging.ERROR)  # the error-path check is expected
        return self_test()
    try:
        return asyncio.run(serve_forever(args))
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
