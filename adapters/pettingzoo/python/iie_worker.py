"""Worker process for the iie-pettingzoo adapter.

Speaks length-prefixed binary frames on stdin/stdout: `<u32 length><u8 tag><body>`, where the
length counts the tag and the body, all little-endian. The first request is `I` (JSON: env,
kwargs, sys_path, episode_limit, spin_us); the reply is `J` (JSON spec). Then:

  R <u64 seed>                        reset            -> O frame
  S <u32 action> * n_agents           step             -> O frame
  T <u32 timestep><u64 seed><f32>*k   reset_to         -> O frame
  P                                   ping             -> O frame (unchanged views)
  C                                   worker CPU time  -> J {"cpu": seconds}
  A <u32 cycles>                      parallel_api_test -> J
  B <u32 steps><u64 seed>             plain-loop bench -> J
  Q                                   quit

O frame body: <u8 flags (1 terminated, 2 truncated, 4 won)><u8 0><u16 0><f32 reward><u32 t>
then obs f32[n*obs_dim], state f32[state_dim], alive u8[n], avail u8[n*n_actions].
An exception in the env is answered with `E` (JSON: type, message, traceback) and the worker
carries on; a malformed request ends the worker.

Only the env's own module is imported (plus numpy, and pettingzoo.test for `A`). File
descriptor 1 is redirected to stderr so a stray print() cannot corrupt the channel.
"""

from __future__ import annotations

import importlib
import json
import os
import select
import struct
import sys
import time
import traceback

PROTOCOL_FD = os.dup(1)
os.dup2(2, 1)
MAX_FRAME = 64 << 20
HEADER = struct.Struct("<IB")
STEP = ord("S")


class ProtocolError(Exception):
    pass


def send(tag, body=b""):
    frame = HEADER.pack(len(body) + 1, tag) + body
    view = memoryview(frame)
    while view:
        written = os.write(PROTOCOL_FD, view)
        view = view[written:]


def send_json(value):
    send(ord("J"), json.dumps(value).encode())


def send_error(exc):
    send(
        ord("E"),
        json.dumps(
            {
                "type": type(exc).__name__,
                "message": str(exc),
                "traceback": traceback.format_exc(),
            }
        ).encode(),
    )


def make_env(request):
    """Imports only the named module and calls its constructor with the recipe's kwargs."""
    for path in request.get("sys_path", []):
        sys.path.insert(0, path)
    target = request["env"]
    module_name, _, ctor = target.partition(":")
    module = importlib.import_module(module_name)
    factory = getattr(module, ctor or "parallel_env")
    return lambda: factory(**request.get("kwargs", {}))


class Session:
    def __init__(self, request):
        import iie_bridge  # numpy and gymnasium come with pettingzoo
        import iie_mpe

        self.np = __import__("numpy")
        self.factory = make_env(request)
        self.request = request
        self.bridge_mod = iie_bridge
        self.mpe = iie_mpe
        self.bridge = self.new_bridge()
        b = self.bridge
        self.n = b.n_agents
        floats = b.obs.size + b.state_buf.size
        self.frame = bytearray(4 + 1 + 12 + 4 * floats + b.alive.size + b.avail.size)
        struct.pack_into("<IB", self.frame, 0, len(self.frame) - 4, ord("O"))
        np = self.np
        off = 17
        rows_and_state = np.frombuffer(self.frame, np.float32, floats, off)
        off += 4 * floats
        alive = np.frombuffer(self.frame, np.uint8, b.alive.size, off)
        avail = np.frombuffer(self.frame, np.uint8, b.avail.size, off + b.alive.size)
        # The bridge writes straight into the frame: a reply is a header and one write.
        b.use_buffers(rows_and_state, alive, avail)
        self.step_fmt = struct.Struct(f"<{self.n}I")
        self.header = struct.Struct("<BxxxfI")

    def new_bridge(self):
        env = self.factory()
        return self.bridge_mod.Bridge(
            env, self.mpe.make_hook(env), self.request.get("episode_limit")
        )

    def send_obs(self, reward=0.0, terminated=False, truncated=False, won=False):
        frame = self.frame
        flags = terminated | (truncated << 1) | (won << 2)
        self.header.pack_into(frame, 5, flags, reward, self.bridge.t)
        # One write: the bridge filled the frame's arrays in place.
        written = os.write(PROTOCOL_FD, frame)
        if written < len(frame):
            view = memoryview(frame)[written:]
            while view:
                view = view[os.write(PROTOCOL_FD, view):]

    def step(self, body):
        if len(body) != self.step_fmt.size:
            raise ProtocolError(f"step with {len(body)} bytes, expected {self.step_fmt.size}")
        self.send_obs(*self.bridge.step_indices(self.step_fmt.unpack(body)))

    def handle(self, tag, body):
        if tag == STEP:
            self.step(body)
        elif tag == ord("R"):
            (seed,) = struct.unpack("<Q", body)
            self.bridge.reset(seed=seed)
            self.send_obs()
        elif tag == ord("T"):
            timestep, seed = struct.unpack_from("<IQ", body)
            values = self.np.frombuffer(body, "<f4", offset=12)
            self.bridge.reset_to(values, timestep, seed)
            self.send_obs()
        elif tag == ord("P"):
            self.send_obs()  # the current views again: a pure protocol round trip
        elif tag == ord("C"):
            send_json({"cpu": time.process_time()})
        elif tag == ord("A"):
            (cycles,) = struct.unpack("<I", body)
            send_json(self.api_test(cycles))
        elif tag == ord("B"):
            steps, seed = struct.unpack("<IQ", body)
            send_json(self.plain_loop(steps, seed))
        else:
            raise ProtocolError(f"unknown request tag {tag}")

    def api_test(self, cycles):
        """PettingZoo's own parallel_api_test on the raw env and on the bridge around it."""
        import contextlib
        import io
        import warnings

        from pettingzoo.test import parallel_api_test

        results = {}
        for which in ("env", "bridge"):
            env = self.factory() if which == "env" else self.new_bridge()
            out = io.StringIO()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                with contextlib.redirect_stdout(out):
                    parallel_api_test(env, num_cycles=cycles)
            results[which] = {
                "output": out.getvalue(),
                "warnings": [
                    f"{w.filename}:{w.lineno}: {w.message}"
                    for w in caught
                    if "pettingzoo" in w.filename
                ],
            }
        return results

    def plain_loop(self, steps, seed):
        """The same env stepped in a plain Python loop: the baseline the bridge is measured
        against. Actions are drawn before timing, as the Rust side's sampling is ~free."""
        np = self.np
        env = self.factory()
        rng = np.random.default_rng(seed)
        agents = list(env.possible_agents)
        sizes = [env.action_space(a).n for a in agents]
        table = [rng.integers(0, n, steps) for n in sizes]
        env.reset(seed=seed)
        episodes = 1
        cpu = time.process_time()
        start = time.perf_counter()
        for t in range(steps):
            env.step({a: int(table[i][t]) for i, a in enumerate(agents) if a in env.agents})
            if not env.agents:
                env.reset(seed=seed + episodes)
                episodes += 1
        elapsed = time.perf_counter() - start
        cpu = time.process_time() - cpu
        return {"steps": steps, "seconds": elapsed, "cpu_seconds": cpu, "episodes": episodes}


class Requests:
    """Request frames from fd 0, read unbuffered: a request usually arrives in one `os.read`."""

    def __init__(self, fd=0):
        self.fd = fd
        self.pending = b""
        self.spin_s = 0.0
        self.poller = None

    def spin(self, spin_us):
        """Poll for each request for up to `spin_us` before sleeping in `os.read` (the
        recipe's `spin_us`: with a CPU to spare, the request is seen without a wake-up)."""
        self.spin_s = max(0, int(spin_us)) * 1e-6
        if self.spin_s:
            self.poller = select.poll()
            self.poller.register(self.fd, select.POLLIN)

    def _wait_readable(self):
        deadline = time.perf_counter() + self.spin_s
        poll = self.poller.poll
        clock = time.perf_counter
        # Any event (data, hang-up, error) ends the spin; the read below reports it.
        while not poll(0) and clock() < deadline:
            pass

    def _fill(self, need):
        while len(self.pending) < need:
            if self.spin_s:
                self._wait_readable()
            chunk = os.read(self.fd, max(need - len(self.pending), 4096))
            if not chunk:
                raise EOFError
            self.pending += chunk

    def next(self):
        """(tag, body), or raises EOFError at the end of input and ProtocolError on a length
        outside 1..=MAX_FRAME (then nothing after it can be trusted)."""
        if len(self.pending) < 5:
            self._fill(5)
        data = self.pending
        length, tag = HEADER.unpack_from(data)
        if length < 1 or length > MAX_FRAME:
            raise ProtocolError(f"frame length {length}")
        end = 4 + length
        if len(data) == end:  # the usual case: exactly one request was waiting
            self.pending = b""
            return tag, data[5:]
        if len(data) < end:
            self._fill(end)
            data = self.pending
        self.pending = data[end:]
        return tag, data[5:end]


def main():
    requests = Requests()
    session = None
    while True:
        try:
            tag, body = requests.next()
        except EOFError:
            # a clean end between frames is a normal shutdown; one inside a frame is not
            return 2 if requests.pending else 0
        except ProtocolError as exc:
            send(ord("E"), json.dumps({"type": "ProtocolError", "message": str(exc), "traceback": ""}).encode())
            return 2
        if tag == STEP and session is not None:
            try:
                session.step(body)
            except ProtocolError as exc:
                send_error(exc)
                return 2
            except Exception as exc:  # the env raised: forward and carry on
                send_error(exc)
            continue
        if tag == ord("Q"):
            return 0
        try:
            if tag == ord("I"):
                session = Session(json.loads(body))
                requests.spin(session.request.get("spin_us", 0))
                send_json(session.bridge.spec(session.request["env"]))
            elif session is None:
                raise ProtocolError("the first request must be I (init)")
            else:
                session.handle(tag, body)
        except ProtocolError as exc:
            send_error(exc)
            return 2
        except Exception as exc:  # the env raised: forward and carry on
            send_error(exc)


if __name__ == "__main__":
    sys.exit(main())
