"""The policy server through openpi's own client (openpi-client from PyPI), its strategies per
connection, and the requests it refuses while it keeps serving the others."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

from tests.helpers import tiny_flow_policy, untrained
from vla.deploy.server import PolicyServer, ServeConfig
from vla.deploy.session import Session
from vla.deploy.wire import packb, unpackb
from vla.inference.strategies import AdaptiveChunking, FixedChunk, TemporalEnsembling
from vla.policy import FlowPolicy, PolicyConfig

openpi_client = pytest.importorskip("openpi_client.websocket_client_policy")
sync_client = pytest.importorskip("websockets.sync.client")


def tiny_policy() -> FlowPolicy:
    return tiny_flow_policy()


def obs(i: int = 0) -> dict:
    rng = np.random.default_rng(i)
    return {"a": rng.normal(size=3).astype(np.float32), "b": rng.normal(size=2).astype(np.float32)}


@pytest.fixture
def server():
    started = []

    def start(mode="strategy", make_strategy=lambda: FixedChunk(h=4), **cfg):
        s = PolicyServer(
            tiny_policy(), ServeConfig(port=0, mode=mode, **cfg), make_strategy
        ).start_in_thread()
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


def client(s: PolicyServer, **kw):
    return openpi_client.WebsocketClientPolicy(host="127.0.0.1", port=s.port, **kw)


def test_openpi_client_gets_metadata_chunks_and_strategy_actions(server) -> None:
    chunk = client(server(mode="chunk"))
    meta = chunk.get_server_metadata()
    assert meta["mode"] == "chunk" and meta["horizon"] == 8 and meta["state_keys"] == {"a": 3, "b": 2}
    out = chunk.infer(obs())
    assert out["actions"].shape == (8, 7) and out["actions"].dtype == np.float32

    fixed = client(server())
    first, second = fixed.infer(obs(1)), fixed.infer(obs(2))
    assert first["actions"].shape == (4, 7) and first["record"]["chunk_size"] == 4
    assert (first["step"], second["step"], second["record"]["replan"]) == (4, 8, 1)

    aac = client(server(make_strategy=lambda: AdaptiveChunking(num_samples=5, alpha=0.5)))
    reply = aac.infer(obs(3))
    assert len(reply["actions"]) == reply["record"]["chunk_size"] and reply["record"]["samples"] == 5
    assert len(reply["record"]["entropy"]) == 8

    ensemble = client(server(make_strategy=lambda: TemporalEnsembling()))
    assert ensemble.infer(obs(4))["actions"].shape == (1, 7)  # it replans every step


def test_the_server_replies_as_the_in_process_strategy_acts() -> None:
    policy = tiny_policy()
    session = Session(policy, "strategy", lambda: FixedChunk(h=4))
    strategy = FixedChunk(h=4)
    strategy.start(1)
    strategy.reset_env(0, 0, 0)
    o = {k: v[None] for k, v in obs(5).items()}
    expected = np.stack([strategy.act(policy, o, [0], [t])[0] for t in range(4)])
    np.testing.assert_array_equal(session.handle(obs(5))["actions"], expected.astype(np.float32))


BAD = [
    ({"a": np.zeros(3, np.float32)}, "missing \\['b'\\]"),
    ({**obs(), "c": np.zeros(1)}, "unexpected \\['c'\\]"),
    ({**obs(), "a": np.zeros(4, np.float32)}, "'a': shape \\[4\\], expected \\[3\\]"),
    ({**obs(), "a": np.array([1.0, np.nan, 0.0])}, "'a': holds NaN"),
    ({**obs(), "a": "text"}, "'a': expected a numeric array"),
    ({**obs(), "delay": 99}, "delay must be an integer in \\[0, 8\\)"),
]


@pytest.mark.parametrize(("request_", "message"), BAD)
def test_a_bad_request_gets_an_error_frame_and_the_connection_keeps_serving(
    server, request_, message
) -> None:
    s = server()
    policy = client(s)
    with pytest.raises(RuntimeError, match=f"bad request: .*{message}"):
        policy.infer(request_)
    assert policy.infer(obs())["actions"].shape == (4, 7)


def test_garbage_text_oversized_frames_and_vanishing_clients(server) -> None:
    s = server(max_request_bytes=2048)
    other = client(s)
    with sync_client.connect(f"ws://127.0.0.1:{s.port}", max_size=None) as ws:
        unpackb(ws.recv())  # the metadata
        for frame, message in [
            (b"\xc1\xff garbage", "not a msgpack message"),
            ("hello", "expected a binary msgpack frame"),
            (b"\x00" * 4096, "4096 bytes, at most 2048"),
            (packb({"a": {b"__ndarray__": True, b"data": b"", b"dtype": "|O", b"shape": [1]}}), "numeric"),
        ]:
            ws.send(frame)
            reply = ws.recv()
            assert isinstance(reply, str) and message in reply, reply
        ws.send(packb(obs()))
        assert unpackb(ws.recv())["actions"].shape == (4, 7)
    ws = sync_client.connect(f"ws://127.0.0.1:{s.port}")
    ws.recv()
    ws.send(packb(obs()))
    ws.close()  # gone before its reply
    assert s.wait_for_sessions(1, timeout=60)  # woken when the session ends; 60 s only bounds a hang
    assert not s.wait_for_sessions(0, timeout=0.1)  # `other` is still open
    assert len(s.sessions) == 1  # only `other` is left
    assert other.infer(obs())["actions"].shape == (4, 7)


def test_an_api_key_refuses_clients_without_it(server) -> None:
    from websockets.exceptions import InvalidStatus

    s = server(api_key="secret")
    with pytest.raises(InvalidStatus, match="401"):
        client(s)
    with pytest.raises(InvalidStatus, match="401"):
        client(s, api_key="wrong")
    assert client(s, api_key="secret").infer(obs())["actions"].shape == (4, 7)


def test_sessions_are_bounded_and_keep_no_history(server) -> None:
    s = server(max_sessions=1)
    first = client(s)
    with sync_client.connect(f"ws://127.0.0.1:{s.port}") as ws, pytest.raises(Exception, match="server busy"):
        ws.recv()
    for i in range(300):
        first.infer(obs(i))
    (session,) = s.sessions
    assert session.requests == 300 and session.strategy.records == []


@pytest.mark.parametrize("delay", [0, 2, 3])
def test_replies_executed_back_to_back_are_the_in_process_rollout(delay: int) -> None:
    """A robot that executes every reply in order and sends its next observation when it reaches the
    overlap runs exactly the actions the in-process strategy would, delay included."""
    policy = tiny_policy()
    session = Session(policy, "strategy", lambda: FixedChunk(h=6, delay=delay))
    executed, overlaps = [], []
    for k in range(5):
        reply = session.handle(obs(k))
        executed += list(reply["actions"])
        overlaps.append(reply["overlap"])
    assert overlaps == [delay] * 5
    strategy = FixedChunk(h=6, delay=delay)
    strategy.start(1)
    strategy.reset_env(0, 0, 0)
    expected, k = [], -1
    for t in range(len(executed)):
        if strategy._due(0):
            k += 1
        o = {key: v[None] for key, v in obs(k).items()}
        expected.append(strategy.act(policy, o, [0], [t])[0])
    np.testing.assert_array_equal(np.array(executed), np.array(expected, dtype=np.float32))


class CountingEnv:
    """A stand-in robot: records the actions it is given; succeeds at step `succeed_at`."""

    def __init__(self, succeed_at: int = 10_000) -> None:
        self.actions, self.succeed_at = [], succeed_at

    def reset(self, seed: int) -> dict:
        self.actions = []
        return obs(seed)

    def step(self, action):
        self.actions.append(np.asarray(action, np.float32))
        success = len(self.actions) >= self.succeed_at
        return obs(len(self.actions)), 0.0, success, {"success": success}


class FakeClock:
    """Time that passes only when the runner sleeps: runner tests are exact under any CPU load."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class LateReply:
    """A future whose reply (computed at once) arrives `latency` seconds of fake time after it was sent."""

    def __init__(self, clock: FakeClock, value: dict, latency: float) -> None:
        self.clock, self.value, self.ready_at = clock, value, clock() + latency

    def done(self) -> bool:
        return self.clock() >= self.ready_at - 1e-9

    def result(self, timeout: float | None = None) -> dict:
        if not self.done():
            import concurrent.futures

            raise concurrent.futures.TimeoutError
        return self.value


def fake_runner(infer, latency: float, first_latency: float = 0.0, **kwargs):
    """A runner on fake time whose requests take `latency` s to answer (the first: `first_latency`)."""
    from vla.deploy.runner import AsyncRunner

    clock = FakeClock()
    sent = []

    def launch(call):
        sent.append(call)
        return LateReply(clock, call(), first_latency if len(sent) == 1 else latency)

    runner = AsyncRunner(
        infer, ["a", "b"], control_hz=100, clock=clock, sleep=clock.sleep, launch=launch, **kwargs
    )
    return runner, clock


def test_the_async_runner_measures_the_delay_and_feeds_it_back() -> None:
    session = Session(tiny_policy(), "strategy", lambda: FixedChunk(h=8, delay=2))
    sent = []

    def record(request):
        sent.append({k: request[k] for k in ("delay", "reset") if k in request})
        return session.handle(request)

    runner, _ = fake_runner(record, latency=0.04)  # 4 control steps at 100 Hz, exactly
    env = CountingEnv()
    log = runner.run_episode(env, seed=3, max_steps=60)
    assert log.steps == 60 and len(env.actions) == 60
    later = log.replans[1:]
    assert later and all(r.delay == 4 for r in later), log.delays  # measured in control steps
    assert all(r.starved == max(0, r.delay - r.overlap) for r in later) and later[0].overlap == 2
    assert later[0].starved == 2 and later[-1].starved == 0  # the fed-back delay closes the gap
    assert [s.get("delay") for s in sent[2:]] == log.delays[1 : len(sent) - 1]  # each carries the last delay
    assert sent[0] == {"reset": True}


@pytest.mark.parametrize("controller", ["delta", "absolute"])
def test_a_stalled_inference_holds_the_robot_then_times_out(controller: str) -> None:
    from vla.deploy.runner import InferenceTimeout

    session = Session(tiny_policy(), "strategy", lambda: FixedChunk(h=4))
    runner, clock = fake_runner(
        session.handle, latency=float("inf"), controller=controller, request_timeout_s=0.5
    )
    env = CountingEnv()
    with pytest.raises(InferenceTimeout, match=r"no reply within 0.5 s .* robot held"):
        runner.run_episode(env, seed=0, max_steps=1000)
    executed, held = env.actions[:4], env.actions[4:]
    assert len(held) == 51 and clock() == pytest.approx(0.54)  # 0.5 s past the request, then stopped
    last = executed[-1]
    expected = last if controller == "absolute" else np.r_[np.zeros(6), last[-1]].astype(np.float32)
    for action in held:  # the hold command, never the last delta again
        np.testing.assert_array_equal(action, expected)


def test_the_runner_without_latency_executes_the_replies_in_order() -> None:
    from vla.deploy.runner import AsyncRunner

    policy = tiny_policy()
    env = CountingEnv(succeed_at=13)
    log = AsyncRunner(Session(policy, "strategy", lambda: FixedChunk(h=4)).handle, ["a", "b"], 0).run_episode(
        env, seed=0, max_steps=50
    )
    assert log.success and log.steps == 13 and log.delays == [0, 0, 0, 0]
    replay = Session(policy, "strategy", lambda: FixedChunk(h=4))
    expected = [a for k in (0, 4, 8, 12) for a in replay.handle(obs(k))["actions"]][:13]
    np.testing.assert_array_equal(np.array(env.actions), np.array(expected))


def test_five_seeded_lift_episodes_through_openpi_client_equal_the_in_process_run(server) -> None:
    """A robosuite robot driven through the server by openpi's client, at delay 0, has exactly the
    outcomes (success, length, replans) of the same episodes rolled out in process."""
    from tests.helpers import ScriptedLiftPolicy
    from vla.deploy.runner import AsyncRunner
    from vla.envs import EnvConfig, RobosuiteEnv
    from vla.envs.initial_states import episode_seeds
    from vla.eval.rollout import RolloutRunner

    class Float32Scripted(ScriptedLiftPolicy):  # sees what a served policy sees: float32 observations
        state_dims: ClassVar[dict] = {"eef_pos": 3, "cube_pos": 3, "gripper_qpos": 2}

        def sample_chunks(self, obs, num_samples=1, **kw):
            obs = {k: np.asarray(obs[k], dtype=np.float32) for k in self.state_dims}
            return super().sample_chunks(obs, num_samples, **kw)

    seeds = episode_seeds("Lift", 5)
    cfg = EnvConfig(task="Lift", max_steps=60)
    runner = RolloutRunner(cfg, num_envs=1)
    try:
        expected, _ = runner.run(Float32Scripted(), FixedChunk(h=4), seeds)
    finally:
        runner.close()
    s = PolicyServer(Float32Scripted(), ServeConfig(port=0), lambda: FixedChunk(h=4)).start_in_thread()
    try:
        remote = client(s)
        env = RobosuiteEnv(cfg)
        logs = [
            AsyncRunner(remote.infer, list(Float32Scripted.state_dims), 0).run_episode(env, seed, 60)
            for seed in seeds
        ]
        env.close()
    finally:
        s.stop()
    assert [(r.success, r.length) for r in expected] == [(log.success, log.steps) for log in logs]
    assert [r.num_replans for r in expected] == [len(log.replans) for log in logs]
    assert 0 < sum(r.success for r in expected) < 5  # outcomes differ between episodes: the check bites


def test_idle_sessions_are_closed_so_a_good_client_is_served(server) -> None:
    """20 clients that connect and send nothing: the 16 that got slots are closed after the idle timeout
    (the close frame says why), and a good client is then served."""
    from websockets.exceptions import ConnectionClosed

    s = server(max_sessions=16, idle_timeout_s=1.0)
    idle = [sync_client.connect(f"ws://127.0.0.1:{s.port}", compression=None) for _ in range(20)]
    reasons = []
    for ws in idle:  # the metadata, then silence until the server closes; or turned away at once
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=10)
            ws.recv(timeout=30)
        reasons.append(closed.value.rcvd.reason if closed.value.rcvd else "")
    assert sum("idle for 1 s" in r for r in reasons) == 16 and sum("busy" in r for r in reasons) == 4
    assert client(s).infer(obs())["actions"].shape == (4, 7)


@pytest.mark.slow  # rendered Lift episodes both ways (~25 s); make test keeps the in-process pixel request test
def test_a_pixel_and_language_policy_drives_lift_through_openpi_client_as_in_process(server) -> None:
    """A policy with a frozen image encoder and the instruction: seeded Lift episodes through openpi's
    client (cameras as uint8 [H, W, 3], the instruction as `prompt`) execute the actions the same policy
    and strategy choose in process, from the same rendered observations."""
    import torch

    from vla.deploy.runner import AsyncRunner
    from vla.envs import EnvConfig, RobosuiteEnv
    from vla.types import DataSpec

    torch.manual_seed(0)
    encoder = {"kind": "tiny", "camera_keys": ["image.agentview"], "image_size": 32}
    policy = FlowPolicy(
        PolicyConfig(
            state_keys=["eef_pos"], horizon=8, head={"kind": "mlp", "hidden_dim": 32}, encoder=encoder
        ),
        DataSpec({"eef_pos": 3}, 7),
    )
    policy.fit_normalizers(torch.randn(50, 3), torch.rand(50, 7) * 0.2 - 0.1)
    untrained(policy).eval()  # its random chunks stay inside the bounds the server holds replies to
    cfg, steps = EnvConfig(task="Lift", max_steps=40, cameras=["agentview"], image_size=32), 12

    class Recording:
        def __init__(self) -> None:
            self.env, self.actions = RobosuiteEnv(cfg), []

        def reset(self, seed):
            return self.env.reset(seed)

        def step(self, action):
            self.actions.append(np.asarray(action, np.float64))
            return self.env.step(action)

    def in_process(seed: int) -> np.ndarray:
        env, strategy = RobosuiteEnv(cfg), FixedChunk(h=4)
        strategy.start(1)
        strategy.reset_env(0, 0, seed)
        obs, actions = env.reset(seed), []
        for t in range(steps):
            batch = {k: np.asarray(obs[k])[None] for k in ("robot0_eef_pos", "agentview_image")}
            batch["eef_pos"] = batch.pop("robot0_eef_pos")  # the canonical names the policy reads
            batch["image.agentview"] = batch.pop("agentview_image")
            action = strategy.act(policy, {**batch, "instruction": [env.instruction]}, [0], [t])[0]
            actions.append(np.asarray(action, np.float64))
            obs, *_ = env.step(action)
        env.close()
        return np.stack(actions)

    s = PolicyServer(policy, ServeConfig(port=0), lambda: FixedChunk(h=4)).start_in_thread()
    try:
        remote = client(s)
        assert remote.get_server_metadata()["inputs"]["image.agentview"]["dtype"] == "uint8"
        # the names the metadata announces, and the raw keys, as clients sent them
        for seed, state_key, camera in (
            (3, "eef_pos", "image.agentview"),
            (4, "robot0_eef_pos", "agentview_image"),
        ):
            robot = Recording()
            runner = AsyncRunner(
                remote.infer,
                [state_key],
                0,
                camera_keys=[camera],
                prompt=robot.env.instruction,
            )
            runner.run_episode(robot, seed, steps)
            robot.env.close()
            np.testing.assert_allclose(np.stack(robot.actions), in_process(seed), atol=1e-5)
    finally:
        s.stop()
