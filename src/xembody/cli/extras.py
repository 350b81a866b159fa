"""Optional dependencies and the extra of pyproject.toml that installs each: a command that
needs a missing one says which to install instead of ending in a traceback."""

from __future__ import annotations

EXTRAS = {
    "mujoco": "sim", "gymnasium": "sim",
    "efficientnet_pytorch": "model", "diffusers": "model", "safetensors": "model",
    "tensorboard": "train",
    "msgpack": "serve", "websockets": "serve",
    "matplotlib": "plot", "av": "video", "pyarrow": "lerobot",
}


def missing_package_message(package: str, what: str = "this command") -> str:
    return (f"{what} needs the Python package {package!r}, which is not installed: "
            f"pip install 'xembody[{EXTRAS[package]}]'")
