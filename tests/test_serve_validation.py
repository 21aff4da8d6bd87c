"""What the server accepts and sends: finite numbers after the float32 cast, real integers and booleans,
finite actions only, one Authorization header, and metadata that names the policy, not a path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.helpers import tiny_flow_policy, untrained
from vla.deploy.session import RequestError, Session
from vla.inference.strategies import FixedChunk


def request(**extra) -> dict:
    return {"a": np.zeros(3, np.float64), "b": np.zeros(2, np.float32), **extra}


def session(mode: str = "strategy") -> Session:
    return Session(tiny_flow_policy(), mode, lambda: FixedChunk(h=4))


def test_a_float64_beyond_float32_is_refused_before_the_policy() -> None:
    with pytest.raises(RequestError, match=r"'a': holds NaN or infinity, or values beyond float32"):
        session().handle(request(a=np.array([1e300, 0.0, 0.0])))


@pytest.mark.parametrize(
    ("controls", "match"),
    [
        ({"reset": "yes"}, r"reset must be true or false"),
        ({"reset": 1}, r"reset must be true or false"),
        ({"reset": True, "episode_seed": 10**17}, r"episode_seed must be an integer in \[0, 2\*\*40\)"),
        ({"reset": True, "episode_seed": True}, r"episode_seed must be an integer"),
        ({"delay": True}, r"delay must be an integer"),
    ],
)
def test_controls_are_real_booleans_and_integers_in_range(controls: dict, match: str) -> None:
    with pytest.raises(RequestError, match=match):
        session("chunk").handle(request(**controls))


def test_a_large_valid_seed_serves_every_request_of_its_episode() -> None:
    s = session("chunk")
    for i in range(3):
        reply = s.handle(request(**({"reset": True, "episode_seed": 2**40 - 1} if i == 0 else {})))
        assert reply["actions"].shape == (8, 7)


def test_non_finite_actions_are_an_error_never_a_reply() -> None:
    s = session("chunk")
    with torch.no_grad():
        s.policy.head.net[-1].bias.fill_(float("nan"))
    with pytest.raises(RequestError, match="non-finite actions"):
        s.handle(request())


def test_two_authorization_headers_are_unauthorized() -> None:
    from websockets.datastructures import Headers

    from vla.deploy.server import PolicyServer, ServeConfig

    server = PolicyServer(tiny_flow_policy(), ServeConfig(port=0, api_key="k"), lambda: FixedChunk(h=4))

    class Connection:
        def respond(self, status, text):
            return int(status), text

    class Request:
        headers = Headers([("Authorization", "Api-Key k"), ("Authorization", "Api-Key k")])

    assert server._authorize(Connection(), Request())[0] == 401
    Request.headers = Headers([("Authorization", "Api-Key k")])
    assert server._authorize(Connection(), Request()) is None


def vision_policy():
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    encoder = {"kind": "tiny", "camera_keys": ["image.agentview"], "image_size": 32}
    head = {"kind": "mlp", "hidden_dim": 32}
    policy = FlowPolicy(
        PolicyConfig(state_keys=["a"], horizon=8, head=head, encoder=encoder), DataSpec({"a": 3}, 7)
    )
    policy.fit_normalizers(torch.randn(50, 3), torch.rand(50, 7) * 2 - 1)
    return untrained(policy).eval()


def test_a_pixel_and_language_policy_is_served_as_it_runs_in_process() -> None:
    policy = vision_policy()
    image = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    state = np.zeros(3, np.float32)
    reply = Session(policy, "chunk").handle(
        {
            "a": state,
            "agentview_image": image,
            "prompt": "lift the red cube",
            "reset": True,
            "episode_seed": 5,
        }
    )
    ours = policy.sample_chunks(
        {"a": state[None], "image.agentview": image[None], "instruction": ["lift the red cube"]},
        1,
        seeds=[5 * 1_000_003],
    )
    np.testing.assert_array_equal(reply["actions"], ours.raw[0, 0].numpy())
    with pytest.raises(RequestError, match=r"missing \['image.agentview'\]"):
        Session(policy, "chunk").handle({"a": state, "prompt": "lift"})
    with pytest.raises(RequestError, match="send the instruction as `prompt`"):
        Session(policy, "chunk").handle({"a": state, "agentview_image": image})
    with pytest.raises(RequestError, match=r"image 'image.agentview': expected a uint8 array"):
        Session(policy, "chunk").handle(
            {"a": state, "agentview_image": image.astype(np.float32), "prompt": "x"}
        )


def test_the_metadata_lists_every_input_with_shape_and_dtype() -> None:
    from vla.deploy.server import PolicyServer, ServeConfig

    server = PolicyServer(vision_policy(), ServeConfig(port=0, mode="chunk"), None)
    assert server.metadata["inputs"] == {
        "a": {"shape": [3], "dtype": "float32"},
        "image.agentview": {"shape": ["H", "W", 3], "dtype": "uint8"},
        "prompt": {"shape": [], "dtype": "str"},
    }
