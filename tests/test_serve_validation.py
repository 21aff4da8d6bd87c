"""What the server accepts and sends: finite numbers after the float32 cast, real integers and booleans,
finite actions only, one Authorization header, and metadata that names the policy, not a path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.helpers import tiny_flow_policy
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
