"""`lerobot-baat-policy-server`: LeRobot's async inference server, admitting the `baat` policy type.

LeRobot 0.6.1's `async_inference/policy_server.py` checks the requested policy type against a
hard-coded list (`async_inference.constants.SUPPORTED_POLICIES`) and never imports third-party plugins,
so it rejects `baat`. This launcher imports the plugin, appends `baat` to that list (the server module
holds a reference to the same list object) and runs the unchanged server with its own CLI flags:

    lerobot-baat-policy-server --host=127.0.0.1 --port=8080 --fps=30

The robot side is LeRobot's own `python -m lerobot.async_inference.robot_client --policy_type=baat ...`
(it registers plugins itself). The server calls `predict_action_chunk` directly, without
`select_action`: BAAT then decodes every chunk with the history flagged absent, as at an episode's first
chunk, because the server does not report which actions the client executed.
"""

from __future__ import annotations

POLICY_TYPE = "baat"


def admit_baat() -> list[str]:
    """Register the plugin and add `baat` to the server's supported policy types; returns the list."""
    import lerobot_policy_baat  # noqa: F401  (registers the policy type and processor steps)
    from lerobot.async_inference import constants

    if POLICY_TYPE not in constants.SUPPORTED_POLICIES:
        constants.SUPPORTED_POLICIES.append(POLICY_TYPE)
    return constants.SUPPORTED_POLICIES


def main() -> None:
    admit_baat()
    from lerobot.async_inference.policy_server import serve

    serve()


if __name__ == "__main__":
    main()
