"""pmdc: reinforcement learning under communication delay for local–remote teleoperation.

Importing ``pmdc`` registers its Gymnasium environments:

* ``pmdc/LocalRemotePush-v0``: two FetchPush arms, the paper's system (needs MuJoCo);
* ``pmdc/LocalRemotePointMass-v0``: its pure-NumPy twin.
"""

from importlib.metadata import version

import gymnasium as gym

__version__ = version("pmdc")

ENV_IDS = ("pmdc/LocalRemotePush-v0", "pmdc/LocalRemotePointMass-v0")

gym.register(
    id="pmdc/LocalRemotePush-v0",
    entry_point="pmdc.envs.local_remote:LocalRemotePushEnv",
)
gym.register(
    id="pmdc/LocalRemotePointMass-v0",
    entry_point="pmdc.envs.point_mass:LocalRemotePointMassEnv",
)

from pmdc.make import METHODS, make_env  # noqa: E402  (after registration)

__all__ = ["ENV_IDS", "METHODS", "__version__", "load_run", "make_env"]


def __getattr__(name: str) -> object:
    """``pmdc.load_run``, imported on first use: ``import pmdc`` does not load PyTorch."""
    if name == "load_run":
        from pmdc.experiments.runs import load_run

        return load_run
    raise AttributeError(f"module 'pmdc' has no attribute {name!r}")
