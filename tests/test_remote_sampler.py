"""Bring your own policy (issue #42): the chunk-sampler protocol, a policy served in mode `sample` and the
remote sampler that runs every strategy on it as if the policy were in process."""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import CONFIG_DIR, F32_TOL
from tests.helpers import RunIf, ScriptedLiftPolicy, tiny_flow_policy, untrained
from vla.deploy.remote import RemoteError, RemoteSampler
from vla.deploy.runner import UnsafeReply
from vla.deploy.server import PolicyServer, ServeConfig
from vla.deploy.session import RequestError, Session
from vla.deploy.wire import packb
from vla.inference.sampler import ChunkSampler, SamplerInfo, UnsupportedSampling
from vla.inference.strategies import (
    AdaptiveChunking,
    BidirectionalDecoding,
    EMABlend,
    FixedChunk,
    InpaintingRTC,
    RelativeChunking,
    TemporalEnsembling,
)
from vla.policy import ChunkSamples

pytestmark = RunIf(module="websockets.sync.client")


def rows(n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"a": rng.normal(size=(n, 3)).astype(np.float32), "b": rng.normal(size=(n, 2)).astype(np.float32)}


class EqualSamples:
    """A deterministic policy (ACT at inference): its N samples of a row are one chunk, from the state."""

    horizon, action_dim, state_dims, deterministic = 8, 7, {"a": 3, "b": 2}, True

    def __init__(self, scale: float = 0.5) -> None:
        self.scale = scale

    def action_bounds(self):
        return np.full(7, -1.0, np.float32), np.full(7, 1.0, np.float32)

    def sample_chunks(self, obs, num_samples=1, *, seeds, deadline=None):
        state = torch.as_tensor(np.concatenate([obs["a"], obs["b"]], 1), dtype=torch.float32)
        chunk = self.scale * torch.tanh(state[:, None, None, :1]).expand(-1, num_samples, 8, 7)
        return ChunkSamples(chunk.clone(), chunk.clone())


@pytest.fixture
def serve():
    started: list[PolicyServer] = []

    def start(policy=None, **cfg) -> PolicyServer:
        server = PolicyServer(policy or tiny_flow_policy(), ServeConfig(port=0, mode="sample", **cfg), None)
        started.append(server.start_in_thread())
        return server

    yield start
    for server in started:
        server.stop()


def url(server: PolicyServer) -> str:
    return f"ws://127.0.0.1:{server.port}"


def test_flow_policy_is_a_chunk_sampler_that_can_inpaint_and_a_scripted_one_cannot() -> None:
    policy = tiny_flow_policy()
    assert isinstance(policy, ChunkSampler)
    info = SamplerInfo.of(policy)
    assert (info.horizon, info.action_dim, info.observation_keys) == (8, 7, ("a", "b"))
    assert info.supports_inpainting and info.supports_noise and not info.deterministic
    scripted = SamplerInfo.of(ScriptedLiftPolicy())  # declares nothing: its signature takes noise only
    assert scripted.supports_noise and not scripted.supports_inpainting
    with pytest.raises(TypeError, match="not a chunk sampler"):
        SamplerInfo.of(object())


def act_through(policy, strategy, steps: int = 12) -> tuple[np.ndarray, list]:
    """Two envs stepped `steps` times from fixed observations (each step's rows differ)."""
    strategy.start(2)
    strategy.reset_env(0, 0, 11)
    strategy.reset_env(1, 1, 12)
    actions = [strategy.act(policy, rows(2, t), [0, 1], [t, t]) for t in range(steps)]
    return np.stack(actions), strategy.records


STRATEGIES = {
    "fixed": lambda: FixedChunk(h=4),
    "ensemble": lambda: TemporalEnsembling(),
    "ema": lambda: EMABlend(h=4),
    "bid": lambda: BidirectionalDecoding(h=4, num_samples=5),
    "aac": lambda: AdaptiveChunking(num_samples=5, alpha=0.5),
    "relative": lambda: RelativeChunking(num_samples=5),
}


def test_every_strategy_acts_on_a_remote_sampler_as_on_the_policy_in_process(serve) -> None:
    policy = tiny_flow_policy()
    server = serve(policy)
    with RemoteSampler(url(server)) as remote, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BID without a weak policy says so
        assert isinstance(remote, ChunkSampler) and not SamplerInfo.of(remote).supports_inpainting
        for name, make in STRATEGIES.items():
            ours, _ = act_through(policy, make())
            theirs, records = act_through(remote, make())
            np.testing.assert_allclose(theirs, ours, **F32_TOL, err_msg=name)
            assert records and all(r.ms > 0 for r in records), name  # the wire's latency, per replan
        assert remote.traffic.requests > 0 and remote.traffic.wire_ms > 0
        with pytest.raises(
            UnsupportedSampling, match=r"rtc: .*remote sampler at ws://.*offers no inpainting"
        ):
            act_through(remote, InpaintingRTC(h=4, overlap=2))
    assert act_through(policy, InpaintingRTC(h=4, overlap=2))[0].shape == (12, 2, 7)  # ours still inpaints


def test_rows_are_split_into_requests_inside_the_servers_bounds(serve) -> None:
    policy = tiny_flow_policy()
    server = serve(policy, batch_rows=3, max_sample_chunks=12)
    obs = rows(7)
    with RemoteSampler(url(server)) as remote:
        out = remote.sample_chunks(obs, 4, seeds=list(range(7)))
        assert remote.traffic.requests == 3 and remote.traffic.rows == 7  # 3 rows x 4 samples = 12 chunks
        ours = policy.sample_chunks(obs, 4, seeds=list(range(7)))
        torch.testing.assert_close(out.raw, ours.raw, **F32_TOL)
        torch.testing.assert_close(out.normalized, ours.normalized, **F32_TOL)
        with pytest.raises(ValueError, match=r"num_samples must be in \[1, 12\]"):
            remote.sample_chunks(rows(1), 13, seeds=[0])


def test_sample_requests_are_checked_like_every_other_request() -> None:
    session = Session(tiny_flow_policy(), "sample", max_rows=4, max_chunks=8)
    ok = {**rows(2), "num_samples": 3, "seeds": [1, 2]}
    assert session.handle(ok)["raw"].shape == (2, 3, 8, 7)
    bad = {
        "more rows than seeds": ({**ok, "seeds": [1]}, r"'a': shape \[2, 3\], expected \[1, 3\]"),
        "too many rows": ({**rows(5), "num_samples": 1, "seeds": list(range(5))}, "1 to 4 integers"),
        "too many chunks": ({**ok, "num_samples": 5}, r"2 rows x 5 samples = 10 chunks, at most 8"),
        "a negative seed": ({**ok, "seeds": [1, -2]}, r"integers in \[0, 2\*\*63\), got -2"),
        "a bool for N": ({**ok, "num_samples": True}, r"num_samples must be an integer"),
        "no seeds": ({**rows(2), "num_samples": 1}, r"missing \['seeds'\]"),
        "a strategy control": ({**ok, "reset": True}, r"unexpected \['reset'\]"),
        "NaN": ({**ok, "a": np.full((2, 3), np.nan, np.float32)}, "NaN or infinity"),
    }
    for case, (request, message) in bad.items():
        with pytest.raises(RequestError, match=message):
            session.handle(request)
        assert case


def test_chunks_outside_the_announced_bounds_never_reach_a_strategy(serve) -> None:
    wild = untrained(tiny_flow_policy())
    wild.action_margin = 0.0  # the bounds are the training range: an untrained head's chunks leave it
    server = serve(wild)
    with (
        RemoteSampler(url(server)) as remote,
        pytest.raises(RemoteError, match="outside the announced bounds"),
    ):
        remote.sample_chunks(rows(2), 20, seeds=[0, 1])

    # and a server that sent them anyway: the client checks again before any strategy sees them
    meta = PolicyServer(tiny_flow_policy(), ServeConfig(port=0, mode="sample"), None).metadata
    bad = np.zeros((1, 1, 8, 7), np.float32)
    bad[0, 0, 3, 2] = 1e3

    class Connection:
        def __init__(self) -> None:
            self.frames = [packb(meta), packb({"raw": bad, "normalized": bad})]

        def recv(self, timeout=None):
            return self.frames.pop(0)

        def send(self, frame):
            pass

        def close(self):
            pass

    remote = RemoteSampler("ws://fake:1", connect=lambda *a: Connection())
    with pytest.raises(
        UnsafeReply, match=r"row 0 sample 0 action 3 dim 2 is 1000, outside the announced bounds"
    ):
        remote.sample_chunks(rows(1), 1, seeds=[0])


def test_a_deterministic_policy_says_so_and_the_evaluator_warns(serve) -> None:
    from vla.evaluate import warn_deterministic

    server = serve(EqualSamples())
    with RemoteSampler(url(server)) as remote:
        assert remote.deterministic and remote.metadata["sampler"]["deterministic"] is True
        samples = remote.sample_chunks(rows(2), 4, seeds=[3, 4]).raw
        assert torch.equal(samples, samples[:, :1].expand_as(samples))  # N equal samples
        strategies = {"fixed": FixedChunk(h=4), "aac": AdaptiveChunking(num_samples=4)}
        with pytest.warns(UserWarning, match=r"deterministic .*\['aac'\] read the samples' spread"):
            assert warn_deterministic(remote, strategies) == ["aac"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_deterministic(tiny_flow_policy(), strategies) == []


def test_a_server_with_an_api_key_refuses_a_client_without_it(serve) -> None:
    server = serve(api_key="s3cret")
    with pytest.raises(RemoteError, match="refused the connection"):
        RemoteSampler(url(server))
    with RemoteSampler(url(server), api_key="s3cret") as remote:
        assert remote.sample_chunks(rows(1), 2, seeds=[0]).raw.shape == (1, 2, 8, 7)


def test_a_strategy_server_is_not_a_sampler() -> None:
    server = PolicyServer(tiny_flow_policy(), ServeConfig(port=0, mode="chunk"), None).start_in_thread()
    try:
        with pytest.raises(ValueError, match="serves mode 'chunk', not 'sample'"):
            RemoteSampler(url(server))
    finally:
        server.stop()


LIFT_DIMS = {"eef_pos": 3, "eef_quat": 4, "gripper_qpos": 2, "object_state": 10}


def lift_policy():
    """An untrained FlowPolicy on Lift's state keys (normalizers fitted on random data)."""
    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    policy = FlowPolicy(
        PolicyConfig(state_keys=list(LIFT_DIMS), horizon=8, head=MLPHeadConfig(hidden_dim=32)),
        DataSpec(dict(LIFT_DIMS), 7),
    )
    policy.fit_normalizers(torch.randn(100, sum(LIFT_DIMS.values())), torch.rand(100, 7) * 2 - 1)
    return untrained(policy).eval()


def compose_eval(overrides: list[str], out: Path):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import open_dict

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("evaluate", overrides=overrides)
    with open_dict(cfg):
        cfg.output_dir, cfg.paths.root_dir = str(out), str(out)
    return cfg


def test_evaluate_takes_one_policy_and_a_websocket_address(tmp_path: Path) -> None:
    from vla.evaluate import evaluate

    with pytest.raises(ValueError, match="give only one of them"):
        evaluate(compose_eval(["remote=ws://127.0.0.1:1", f"ckpt_path={tmp_path}"], tmp_path / "both"))
    with pytest.raises(ValueError, match="remote must be a websocket address"):
        evaluate(compose_eval(["remote=http://x:1"], tmp_path / "http"))
    with pytest.raises(ValueError, match=r"ckpt_path is required.*or remote=ws://host:port"):
        evaluate(compose_eval([], tmp_path / "none"))
    with pytest.raises(RemoteError, match="cannot connect"):  # nothing listens there: refused at once
        evaluate(compose_eval(["remote=ws://127.0.0.1:1"], tmp_path / "closed"))


@pytest.mark.slow  # an integration run (Lift envs, ~30 s on a busy machine); the contract has fast tests above
def test_evaluate_runs_strategies_on_a_remote_policy(serve, tmp_path: Path) -> None:
    from vla.evaluate import evaluate

    server = serve(lift_policy())
    common = [f"remote={url(server)}", "num_episodes=2", "num_envs=1", "max_steps=10", "progress=false"]
    strategies = ["strategy=[fixed,aac]", "strategies.fixed.h=4", "strategies.aac.num_samples=3"]
    metrics = evaluate(compose_eval([*common, *strategies], tmp_path / "eval"))
    for name in ("fixed", "aac"):
        assert metrics[f"eval/Lift/{name}/ms_per_inference"] > 0
    assert metrics["eval/Lift/fixed/samples_per_episode"] == 3  # 10 steps, h = 4: 3 replans of 1 sample
    assert metrics["eval/Lift/aac/samples_per_episode"] >= 3 * 2  # N = 3, at least two replans in 10 steps
    assert (tmp_path / "eval" / "Lift" / "episodes.csv").is_file()


# scripts/serve_lerobot.py's sampler, on stand-ins with LeRobot's interfaces (the real policy: make test-interop)
@functools.cache
def serve_lerobot():
    """scripts/serve_lerobot.py as a module (loaded once: its classes stay the same objects)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "serve_lerobot.py"
    spec = importlib.util.spec_from_file_location("serve_lerobot", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


NAMES = ["a.0", "a.1", "a.2", "b.0", "b.1"]
INFO = {
    "features": {
        "observation.state": {"names": NAMES[:3]},
        "observation.environment_state": {"names": NAMES[3:]},
    }
}
INPUTS = {"observation.state": (3,), "observation.environment_state": (2,)}


class StandInDiffusion:
    """DiffusionModel's two calls the server makes: a state-only conditioning, then a seeded sample."""

    def _prepare_global_conditioning(self, batch):
        return torch.cat([batch["observation.state"], batch["observation.environment_state"]], -1).flatten(1)

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None):
        x = torch.randn((batch_size, 4, 2), generator=generator) if noise is None else noise
        return 0.5 * torch.tanh(x + global_cond[:, :2, None].sum(1, keepdim=True))


class StandInPolicy:
    def __init__(self, kind: str = "diffusion", n_obs_steps: int = 1, scheduler: str = "DDPM") -> None:
        from types import SimpleNamespace

        action = SimpleNamespace(shape=(2,))
        self.config = SimpleNamespace(
            type=kind, n_obs_steps=n_obs_steps, horizon=4, chunk_size=4, n_action_steps=2, max_action_dim=2,
            output_features={"action": action}, device="cpu", noise_scheduler_type=scheduler,
        )  # fmt: skip
        self.diffusion = StandInDiffusion()

    def predict_action_chunk(self, batch):  # ACT: one chunk per observation
        return 0.5 * torch.tanh(batch["observation.state"][:, None, :2]).expand(-1, 4, -1)


class StandInFlow(StandInPolicy):
    """SmolVLA / pi0's call: predict_action_chunk(batch, noise=[B, chunk_size, max_action_dim]) (padded)."""

    def __init__(self) -> None:
        super().__init__("smolvla")
        self.config.max_action_dim, self.resets = 3, 0

    def reset(self) -> None:
        self.resets += 1

    def predict_action_chunk(self, batch, noise=None):
        return 0.5 * torch.tanh(noise + batch["observation.state"][:, None, :1])


def lerobot_sampler(kind: str = "diffusion", policy=None, **kw):
    serve = serve_lerobot()
    features = serve.FeatureMap(INFO, INPUTS, language=False, source="dataset")
    bounds = serve.action_bounds({"action": {"min": [-1.0, 0.5], "max": [1.0, 0.5]}})
    policy = policy or StandInPolicy(kind, **kw)
    return serve.LeRobotSampler(policy, dict, lambda x: 2 * x, features, bounds, "policy")


def test_a_flow_matching_lerobot_policy_gets_each_rows_noise_from_its_seed() -> None:
    sampler = lerobot_sampler(policy=StandInFlow())
    obs = rows(2)
    both = sampler.sample_chunks(obs, 3, seeds=[5, 6])
    assert both.raw.shape == (2, 3, 4, 2) and sampler.policy.resets == 2  # D = 2 of the padded 3
    alone = sampler.sample_chunks({k: v[1:] for k, v in obs.items()}, 3, seeds=[6])
    torch.testing.assert_close(both.raw[1:], alone.raw)
    noise = torch.randn((3, 4, 3), generator=torch.Generator().manual_seed(6))
    expected = 0.5 * torch.tanh(noise + torch.as_tensor(obs["a"][1, :1]))[..., :2]
    torch.testing.assert_close(both.normalized[1], expected)


def test_a_lerobot_policy_reads_our_keys_from_the_datasets_names_and_samples_each_row_from_its_seed() -> None:
    sampler = lerobot_sampler()
    assert sampler.state_dims == {"a": 3, "b": 2} and not sampler.deterministic and sampler.horizon == 4
    low, high = sampler.action_bounds()  # the range widened by ACTION_MARGIN; a constant dim by 1 each way
    np.testing.assert_allclose(np.stack([low, high]), [[-2.0, -1.5], [2.0, 2.5]])
    obs = {"a": rows(2)["a"], "b": rows(2)["b"]}
    both = sampler.sample_chunks(obs, 3, seeds=[5, 6])
    alone = sampler.sample_chunks({k: v[1:] for k, v in obs.items()}, 3, seeds=[6])
    torch.testing.assert_close(both.raw[1:], alone.raw)  # a row's chunks do not depend on its batch
    torch.testing.assert_close(both.raw, 2 * both.normalized)  # raw is the post-processor's output
    # N = 1 is what LeRobot's select_action samples after torch.manual_seed(seed)
    torch.manual_seed(5)
    cond = torch.as_tensor(np.concatenate([obs["a"][:1], obs["b"][:1]], 1))
    theirs = StandInDiffusion().conditional_sample(1, cond, None)
    torch.testing.assert_close(sampler.sample_chunks(obs, 1, seeds=[5, 6]).normalized[0], theirs)
    # DDIM (no noise after the first): every row in one call, the same chunks as row by row
    ddim = lerobot_sampler(scheduler="DDIM")
    assert ddim.ddim and not sampler.ddim
    torch.testing.assert_close(ddim.sample_chunks(obs, 3, seeds=[5, 6]).raw, both.raw)


def test_a_served_lerobot_policy_is_a_remote_sampler_and_act_says_it_is_deterministic(serve) -> None:
    for kind, deterministic in (("diffusion", False), ("act", True)):
        server = serve(lerobot_sampler(kind))
        with RemoteSampler(url(server)) as remote:
            assert remote.deterministic is deterministic and remote.state_dims == {"a": 3, "b": 2}
            samples = remote.sample_chunks(rows(2), 3, seeds=[1, 2]).raw
            assert samples.shape == (2, 3, 4, 2)
            assert torch.equal(samples[:, 0], samples[:, 1]) is deterministic


def test_what_serve_lerobot_cannot_serve_is_refused_with_the_reason() -> None:
    serve = serve_lerobot()
    with pytest.raises(serve.ServeError, match=r"n_obs_steps=2: the policy reads an observation history"):
        lerobot_sampler(n_obs_steps=2)
    with pytest.raises(serve.ServeError, match=r"policy type 'vqbet' is not served here"):
        lerobot_sampler("vqbet")
    with pytest.raises(serve.ServeError, match=r"column 'x' is not `<observation key>.<index>`"):
        serve.FeatureMap(
            {"features": {"observation.state": {"names": ["x"]}}}, {"observation.state": (1,)}, False, "d"
        )
    with pytest.raises(serve.ServeError, match=r"columns of 'a' are not contiguous"):
        serve.state_columns("observation.state", ["a.0", "b.0", "a.1"], "d")
    with pytest.raises(serve.ServeError, match=r"observation.state has 3 columns, the policy reads 4"):
        serve.FeatureMap(INFO, {"observation.state": (4,)}, False, "d")
    with pytest.raises(
        serve.ServeError, match=r"no observation key maps onto the policy's input 'observation.x'"
    ):
        serve.FeatureMap(INFO, {"observation.x": (1,)}, False, "d")


def test_serve_yaml_sets_every_server_field_and_mode_sample_is_one_of_its_modes() -> None:
    """scripts/serve.py builds ServeConfig from every one of its fields in configs/serve.yaml."""
    import dataclasses

    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from vla.utils.config import build_dataclass

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("serve", overrides=["ckpt_path=x", "mode=sample"])
    fields = {f.name: cfg[f.name] for f in dataclasses.fields(ServeConfig)}
    serve = build_dataclass(ServeConfig, fields, "serve")
    assert (serve.mode, serve.max_sample_chunks) == ("sample", 4096)


def test_rollouts_run_a_sampler_that_has_no_train_or_eval_mode() -> None:
    """A remote sampler is no torch module: the rollout runner leaves its mode alone (it had none to set)."""
    from vla.envs import EnvConfig
    from vla.eval.rollout import RolloutRunner

    meta = PolicyServer(lift_policy(), ServeConfig(port=0, mode="sample"), None).metadata

    class Connection:  # a server whose every chunk holds the arm still
        def __init__(self) -> None:
            self.first = True

        def recv(self, timeout=None):
            first, self.first = self.first, False
            return (
                packb(meta)
                if first
                else packb(
                    {
                        "raw": np.zeros((1, 1, 8, 7), np.float32),
                        "normalized": np.zeros((1, 1, 8, 7), np.float32),
                    }
                )
            )

        def send(self, frame):
            pass

        def close(self):
            pass

    remote = RemoteSampler("ws://fake:1", connect=lambda *a: Connection())
    assert not hasattr(remote, "training")
    runner = RolloutRunner(EnvConfig(task="Lift", max_steps=8))
    try:
        results, records = runner.run(remote, FixedChunk(h=4), [0])
    finally:
        runner.close()
    assert results[0].length == 8 and [r.step for r in records] == [0, 4]
