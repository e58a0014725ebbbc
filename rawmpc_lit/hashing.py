"""Short, stable hashes of resolved configs: they name cached stage artifacts and results."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping

from omegaconf import DictConfig, OmegaConf

import rawmpc_lit


def config_hash(cfg: DictConfig | Mapping, drop: tuple[str, ...] = ()) -> str:
    """12 hex digits of the resolved ``cfg`` without the dotted keys in ``drop``; the package
    version is part of it, so a new release never reuses an old artifact."""
    data = OmegaConf.to_container(OmegaConf.create(cfg), resolve=True)
    for dotted in drop:
        *parents, leaf = dotted.split(".")
        node = data
        for key in parents:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    text = json.dumps({"version": rawmpc_lit.__version__, "config": data}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]
