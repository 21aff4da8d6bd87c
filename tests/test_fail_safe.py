"""What a hostile (or broken) party cannot make the deploy path do: the robot never executes NaN or an action
far outside the policy's bounds, every way out of an episode holds the robot first, the server refuses
states it would have to pad and actions beyond its bounds, a checkpoint cannot carry absurd statistics or
sizes, a sampling call cannot hold the inference thread forever, and refused frames neither keep a slot
nor escape the rate limit of their address (issue #37, rows 1-9, 19 and 21)."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.helpers import tiny_flow_policy
from tests.test_serve import CountingEnv, FakeClock, LateReply, client, fake_runner, obs, server  # noqa: F401
from vla.deploy.runner import AsyncRunner, InferenceTimeout, UnsafeReply, bounds_from_metadata
from vla.deploy.session import RequestError, Session
from vla.inference.strategies import FixedChunk

sync_client = pytest.importorskip("websockets.sync.client")

HOLD = np.r_[np.zeros(6), 1.0].astype(np.float32)  # zero motion, the gripper as last commanded (closed)


class ScriptedServer:
    """A fake server: replies with `actions` (4 x 7), or with `bad` from request `bad_at` on."""

    def __init__(self, bad, bad_at: int = 1) -> None:
        self.bad, self.bad_at, self.requests = bad, bad_at, 0

    def __call__(self, request: dict) -> dict:
        self.requests += 1
        if self.requests > self.bad_at:
            if isinstance(self.bad, BaseException):
                raise self.bad
            return {"actions": self.bad}
        return {"actions": np.tile([0.5, 0, 0, 0, 0, 0, 1.0], (4, 1)).astype(np.float32)}


def runner_on(infer, **kwargs) -> AsyncRunner:
    return AsyncRunner(infer, ["a", "b"], 0, launch=_now, **kwargs)


def _now(call):
    from concurrent.futures import Future

    future: Future = Future()
    try:
        future.set_result(call())
    except BaseException as err:
        future.set_exception(err)
    return future


# --- row 1: the robot side checks every action before it reaches the env ---------------------------------


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.full((4, 7), np.nan, np.float32), "non-finite"),
        (np.full((4, 7), 3e38, np.float32), "outside the announced bounds"),
        (np.zeros((0, 7), np.float32), r"shape \[0, 7\]"),
        (np.zeros((4, 3), np.float32), "3 wide"),
    ],
)
def test_a_reply_that_is_not_safe_is_never_executed_and_the_robot_holds(bad, match) -> None:
    env = CountingEnv()
    bounds = (np.full(7, -1.0), np.full(7, 1.0))
    with pytest.raises(UnsafeReply, match=match):
        runner_on(ScriptedServer(bad), action_bounds=bounds).run_episode(env, seed=0, max_steps=400)
    executed = np.array(env.actions)
    assert np.all(np.isfinite(executed)) and np.all(np.abs(executed) <= 1)
    assert len(executed) == 5  # the first reply's 4 actions, then the hold command, then the episode ends
    np.testing.assert_array_equal(executed[-1], HOLD)


def test_the_bounds_come_from_the_servers_metadata() -> None:
    policy = tiny_flow_policy()
    from vla.deploy.server import PolicyServer, ServeConfig

    meta = PolicyServer(policy, ServeConfig(port=0), lambda: FixedChunk(h=4)).metadata
    low, high = bounds_from_metadata(json.loads(json.dumps(meta)))  # as a client gets it
    np.testing.assert_allclose(low, policy.action_bounds()[0], rtol=1e-6)
    np.testing.assert_allclose(high, policy.action_bounds()[1], rtol=1e-6)
    assert bounds_from_metadata({}) is None
    with pytest.raises(ValueError, match="not a range"):
        bounds_from_metadata({"action_bounds": {"low": [1.0], "high": [0.0]}})


# --- rows 2 and 3: every request has a timeout, and every way out holds the robot first -----------------


def test_a_first_request_that_stalls_times_out() -> None:
    session = Session(tiny_flow_policy(), "strategy", lambda: FixedChunk(h=4))
    runner, clock = fake_runner(session.handle, latency=0.0, first_latency=float("inf"), request_timeout_s=2)
    env = CountingEnv()
    with pytest.raises(InferenceTimeout, match="no reply within 2 s to the observation sent at step 0"):
        runner.run_episode(env, seed=0, max_steps=100)
    assert env.actions == [] and clock() == pytest.approx(2.0, abs=0.01)  # nothing was commanded: none held


@pytest.mark.parametrize(
    ("failure", "error"),
    [
        (RuntimeError("bad request: something"), RuntimeError),  # an error reply (openpi raises it)
        (KeyboardInterrupt(), KeyboardInterrupt),  # Ctrl-C while the request is in flight
    ],
)
def test_an_error_reply_or_ctrl_c_holds_the_robot_before_the_episode_ends(failure, error) -> None:
    env = CountingEnv()
    with pytest.raises(error):
        runner_on(ScriptedServer(failure)).run_episode(env, seed=0, max_steps=400)
    assert len(env.actions) == 5
    np.testing.assert_array_equal(env.actions[-1], HOLD)


def test_ctrl_c_inside_the_env_step_holds_the_robot() -> None:
    class InterruptedEnv(CountingEnv):
        def step(self, action):
            if len(self.actions) == 2:
                self.actions.append(np.asarray(action, np.float32))  # the step under way when Ctrl-C came
                raise KeyboardInterrupt
            return super().step(action)

    env = InterruptedEnv()
    with pytest.raises(KeyboardInterrupt):
        runner_on(ScriptedServer(None, bad_at=10**6)).run_episode(env, seed=0, max_steps=400)
    np.testing.assert_array_equal(env.actions[-1], HOLD)


def test_a_timeout_at_control_hz_zero_holds_the_robot() -> None:
    clock = FakeClock()
    replies = ScriptedServer(None, bad_at=10**6)
    sent = []

    def launch(call):
        sent.append(call)
        return LateReply(clock, call(), 0.0 if len(sent) == 1 else float("inf"))

    runner = AsyncRunner(
        replies, ["a", "b"], 0, clock=clock, sleep=clock.sleep, launch=launch, request_timeout_s=0.5
    )
    env = CountingEnv()
    with pytest.raises(InferenceTimeout, match=r"no reply within 0\.5 s"):
        runner.run_episode(env, seed=0, max_steps=400)
    assert len(env.actions) == 5
    np.testing.assert_array_equal(env.actions[-1], HOLD)


# --- rows 4 and 6: the server checks what goes out and what comes in ---------------------------------


@pytest.mark.parametrize("mode", ["chunk", "strategy"])
def test_finite_actions_beyond_the_bounds_are_never_sent(mode: str) -> None:
    policy = tiny_flow_policy()
    session = Session(policy, mode, lambda: FixedChunk(h=4))
    huge = {"a": np.full(3, 3e38, np.float32), "b": np.zeros(2, np.float32)}  # finite float32 states
    with pytest.raises(RequestError, match=r"outside the announced bounds|non-finite"):
        session.handle(huge)
    with torch.no_grad():
        policy.head.net[-1].bias.fill_(1e6)  # finite, and a million times the training range
    with pytest.raises(RequestError, match=r"outside the announced bounds .*none were sent"):
        Session(policy, mode, lambda: FixedChunk(h=4)).handle(obs())


def test_a_state_narrower_than_announced_is_refused_not_padded() -> None:
    session = Session(tiny_flow_policy(), "chunk")
    with pytest.raises(RequestError, match=r"observation 'a': shape \[1\], expected \[3\]"):
        session.handle({"a": np.array([0.5], np.float32), "b": np.zeros(2, np.float32)})


# --- rows 5, 7 and 8: what a checkpoint's config and statistics may ask for -------------------------


@pytest.mark.parametrize("scale", [1e38, 2e6, -1.0, 0.0, 1e-9])
def test_normalizer_scales_outside_the_stated_range_are_refused_at_load(tmp_path: Path, scale: float) -> None:
    from safetensors.torch import load_file, save_file

    from vla.pretrained import PretrainedError, from_pretrained, save_pretrained

    out = save_pretrained(tiny_flow_policy(), tmp_path / "policy")
    for name in ("model.safetensors", "normalizer.safetensors"):  # both, so they agree with each other
        tensors = load_file(out / name)
        tensors["action_normalizer.scale"][0] = scale
        save_file(tensors, out / name)
    with pytest.raises(
        PretrainedError, match=r"action_normalizer\.scale has 1 entries outside \[1e-07, 1e\+06\]"
    ):
        from_pretrained(out)


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (
            ("policy", "num_inference_steps"),
            10**9,
            r"num_inference_steps must be a whole number in \[1, 1000\]",
        ),
        (("policy", "head", "num_layers"), 10**6, r"num_layers must be a whole number in \[1, 128\]"),
        (("policy", "horizon"), 10**6, r"horizon must be a whole number in \[1, 1024\]"),
    ],
)
def test_counts_beyond_their_bounds_are_refused_from_the_config_alone(
    tmp_path: Path, monkeypatch, path: tuple, value: int, match: str
) -> None:
    from vla import load_checks
    from vla.pretrained import PretrainedError, from_pretrained, save_pretrained

    out = save_pretrained(tiny_flow_policy(), tmp_path / "policy")
    config = json.loads((out / "config.json").read_text())
    node = config
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    (out / "config.json").write_text(json.dumps(config))

    def never(*args, **kwargs):
        raise AssertionError("a module was built before the config's counts were checked")

    monkeypatch.setattr(load_checks, "expected_shapes", never)
    with pytest.raises(PretrainedError, match=match):
        from_pretrained(out)


def test_every_count_of_the_heads_and_the_encoder_is_bounded() -> None:
    from vla.models.encoders.base import EncoderConfig
    from vla.models.groot_head import GrootHeadConfig
    from vla.models.mlp_head import MLPHeadConfig

    for cls, fields in (
        (MLPHeadConfig, ["hidden_dim", "num_layers", "time_dim"]),
        (
            GrootHeadConfig,
            [
                "num_layers",
                "num_heads",
                "num_future_tokens",
                "num_embodiments",
                "max_seq_len",
                "vl_adapter_layers",
            ],
        ),
        (EncoderConfig, ["image_size", "max_text_tokens", "tiny_layers"]),
    ):
        for name in fields:
            with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} must be a whole number in"):
                cls(**{name: 10**7})
    with pytest.raises(
        ValueError, match=r"AdaptiveChunking\.num_samples must be a whole number in \[1, 1024\]"
    ):
        from vla.inference.strategies import AdaptiveChunking

        AdaptiveChunking(num_samples=10**6)


@pytest.mark.parametrize("batched", [False, True])
def test_a_sampling_call_past_its_deadline_fails_and_the_next_is_served(batched: bool) -> None:
    import time

    from vla.deploy.batcher import InferenceBatcher, ServedPolicy
    from vla.policy import InferenceDeadline

    policy = tiny_flow_policy()
    with pytest.raises(InferenceDeadline, match="past its deadline"):
        policy.sample_chunks(obs_batch(), 1, seeds=[0], deadline=time.monotonic() - 1)
    batcher = InferenceBatcher(policy, 0.0, 8, deadline_s=1.0) if batched else None
    session = Session(ServedPolicy(policy, batcher, deadline_s=1.0), "chunk")
    try:
        policy.cfg.num_inference_steps = 10**9  # what a config past the check would ask: it never ends alone
        with pytest.raises(InferenceDeadline):
            session.handle(obs())
        policy.cfg.num_inference_steps = 4
        assert session.handle(obs())["actions"].shape == (8, 7)  # the inference thread is free again
    finally:
        if batcher is not None:
            batcher.close()


def obs_batch() -> dict:
    return {k: v[None] for k, v in obs().items()}


# --- row 19: prompts are capped, and so is what their encodings hold --------------------------------


def test_a_megabyte_prompt_is_refused_before_the_encoder() -> None:
    from tests.test_serve_validation import vision_policy

    image = np.zeros((32, 32, 3), np.uint8)
    with pytest.raises(RequestError, match=r"prompt: 1000000 characters, at most 2048"):
        Session(vision_policy(), "chunk").handle(
            {"a": np.zeros(3, np.float32), "agentview_image": image, "prompt": "x" * 10**6}
        )


# --- rows 9 and 21: refused frames keep no slot, and the rate limit is per address -------------------


def test_clients_sending_only_refused_frames_are_closed_so_a_good_client_is_served(server) -> None:  # noqa: F811
    """16 clients holding every slot with a text frame every 0.2 s: refused frames are no activity, so the
    idle timeout (1 s) frees their slots, and a good client is served."""
    from websockets.exceptions import ConnectionClosed

    s = server(max_sessions=16, idle_timeout_s=1.0, max_requests_per_s=None)
    stop = threading.Event()
    closed = []

    def junk() -> None:
        with sync_client.connect(f"ws://127.0.0.1:{s.port}", compression=None) as ws:
            ws.recv(timeout=10)  # the metadata
            try:
                while not stop.is_set():
                    ws.send("junk")
                    ws.recv(timeout=10)  # "bad request: expected a binary msgpack frame"
                    stop.wait(0.2)
            except ConnectionClosed as err:
                closed.append(err.rcvd.reason if err.rcvd else "")

    threads = [threading.Thread(target=junk, daemon=True) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    stop.set()
    assert len(closed) == 16 and all("no request served" in r for r in closed), closed
    assert client(s).infer(obs())["actions"].shape == (4, 7)


def test_the_rate_limit_is_shared_by_the_connections_of_one_address(server) -> None:  # noqa: F811
    from vla.deploy.server import ServeConfig

    assert ServeConfig().max_requests_per_s == 100.0  # on by default
    s = server(max_requests_per_s=1.0)  # a burst of 2 per address
    first, second = client(s), client(s)
    replies = []
    for policy in (first, second, first, second):
        try:
            replies.append(policy.infer(obs())["actions"].shape)
        except RuntimeError as err:
            replies.append(str(err))
    assert replies[:2] == [(4, 7), (4, 7)]
    assert all("rate limited: at most 1 requests/s per client address" in r for r in replies[2:]), replies
