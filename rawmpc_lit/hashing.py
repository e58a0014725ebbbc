"""Short, stable hashes of resolved configs: they name cached stage artifacts and results."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping

from omegaconf import DictConfig, OmegaConf

import rawmpc_lit


def config_hash(
    cfg: DictConfig | Mapping, drop: tuple[str, ...] = (), code: str | None = None
) -> str:
    """12 hex digits of the resolved ``cfg`` without the dotted keys in ``drop``; the package
    version is part of it, and so is ``code`` if given (a ``fingerprint.code_fingerprint`` of
    what computes the artifact), so that changed code never reuses an old artifact."""
    data = OmegaConf.to_container(OmegaConf.create(cfg), resolve=True)
    for dotted in drop:
        *parents, leaf = dotted.split(".")
        node = data
        for key in parents:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    payload = {"version": rawmpc_lit.__version__, "config": data}
    if code is not None:
        payload["code"] = code
    text = json.dumps(payload, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]
