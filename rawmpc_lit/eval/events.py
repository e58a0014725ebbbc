"""Event-prediction quality (paper Table 10) on held-out rollouts that contain collisions.

A held-out route is driven by random smooth candidates and, half of the segments, full throttle
into the traffic; only episodes with a collision count. The world model rolls a window anchored
on every step of the episode out with the executed actions (padded as in training), and each
predicted event probability of a step inside the episode is compared, at 0.5, with what
happened. Per episode and event type the confusion counts are kept (``tp``, ``fp``, ``fn``,
``tn``) with the summed probabilities at steps with and without the event and histograms of the
predicted logits at those steps, so that accuracy, recall, precision, the mean probabilities and
the AUROC (threshold-free: how well the model ranks event steps above the others) pool over any
set of episodes. For any collision the histograms are also kept per step ahead ``k`` of the
rollout, for an AUROC at each ``k`` (``any_collision/auroc_k<k>``): how far ahead the model still
tells a collision step from the others; and the recall and precision at 0.5 among the steps ``k``
ahead (``any_collision/recall_k<k>``, ``precision_k<k>``): a pooled recall can come from a model
that fires at nearly every step far enough ahead.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.lit.windows import drive_episode, episode_windows
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.candidates import CandidateSampler

EVENT_GROUPS = (*EVENT_TYPES, "any_collision")
LOGIT_EDGES = np.linspace(-8.0, 8.0, 65)
"""Bins of the logit histograms the AUROC is pooled from (64 bins of 0.25; logits beyond fall in
the end bins)."""
BINS = range(len(LOGIT_EDGES) - 1)
FIRING_BINS = np.flatnonzero(LOGIT_EDGES[:-1] >= 0.0)
"""The bins of logits of 0 and above: a probability of at least 0.5."""
AHEAD_GROUP = "any_collision"
"""The group whose AUROC is also kept per step ahead."""


def risky_episode(env, seed: int, horizon: int, max_steps: int = 200) -> dict[str, np.ndarray]:
    """A held-out episode under risky driving (half the segments full throttle)."""
    sampler, rng = CandidateSampler(), np.random.default_rng(seed)
    plan: list[np.ndarray] = []
    throttle = np.array([0.0, 1.0, 0.0], dtype=np.float32)

    def policy(obs, info):
        if not plan:
            segment = sampler.sample(1, horizon, rng)[0]
            plan.extend(np.tile(throttle, (horizon, 1)) if rng.random() < 0.5 else segment)
        return plan.pop(0)

    return drive_episode(env, policy, max_steps, seed=seed)


def predicted_events(model: WorldModel, episode: Mapping[str, np.ndarray], horizon: int):
    """``(truth, probability, ahead)``: ``(steps, 4)`` boolean and float and ``(steps,)`` the
    step ``k`` (1..``horizon``) of the rollout each row is, over the future steps of the
    episode's padded windows (one anchored on every step with a next one; steps past its end left
    out): the collision that ends an episode is scored at every step ``k`` of the horizon it can
    be."""
    h = model.cfg.history
    windows = episode_windows(episode, h, horizon, padded=True)
    with torch.inference_mode():
        prediction = model.eval().predict(
            windows["bev"][:, :h].float(),
            windows["ego"][:, :h].float(),
            windows["actions"][:, : h - 1].float(),
            windows["actions"][:, None, h - 1 :].float(),
        )
    valid = windows["mask"][:, h:].numpy().reshape(-1)
    truth = windows["events"][:, h:].numpy().reshape(-1, len(EVENT_TYPES))[valid] > 0.5
    probability = prediction.events[:, 0].numpy().reshape(-1, len(EVENT_TYPES))[valid]
    ahead = np.broadcast_to(np.arange(1, horizon + 1), windows["mask"][:, h:].shape)
    return truth, probability, ahead.reshape(-1)[valid]


def logit_histograms(y: np.ndarray, prob: np.ndarray, prefix: str) -> dict[str, float]:
    """``<prefix>/hist_pos|hist_neg/<j>``: how many steps with (``y``) and without the event
    have their predicted logit in bin ``j`` of ``LOGIT_EDGES``."""
    clipped = np.clip(prob, 1e-7, 1 - 1e-7)
    logit = np.clip(np.log(clipped) - np.log1p(-clipped), LOGIT_EDGES[0], LOGIT_EDGES[-1])
    out: dict[str, float] = {}
    for side, steps in (("pos", y), ("neg", ~y)):
        counts, _ = np.histogram(logit[steps], bins=LOGIT_EDGES)
        out.update({f"{prefix}/hist_{side}/{j}": float(c) for j, c in enumerate(counts)})
    return out


def confusion(
    truth: np.ndarray,
    probability: np.ndarray,
    threshold: float = 0.5,
    ahead: np.ndarray | None = None,
) -> dict[str, float]:
    """``<group>/tp|fp|fn|tn`` at ``threshold`` for each event type and for any collision (its
    probability: the larger of the two collisions'), ``<group>/p_pos|p_neg``, the summed
    probability over the steps with and without the event, and ``<group>/hist_pos|hist_neg/<j>``
    (``logit_histograms``). With ``ahead``, each row's step ``k`` of the rollout, any collision's
    histograms also per ``k``: ``any_collision/k<k>/hist_pos|hist_neg/<j>``."""
    columns = {name: (truth[:, j], probability[:, j]) for j, name in enumerate(EVENT_TYPES)}
    columns["any_collision"] = (truth[:, :2].any(axis=1), probability[:, :2].max(axis=1))
    out: dict[str, float] = {}
    for name, (y, prob) in columns.items():
        p = prob > threshold
        out[f"{name}/tp"] = float(np.sum(y & p))
        out[f"{name}/fp"] = float(np.sum(~y & p))
        out[f"{name}/fn"] = float(np.sum(y & ~p))
        out[f"{name}/tn"] = float(np.sum(~y & ~p))
        out[f"{name}/p_pos"] = float(prob[y].sum())
        out[f"{name}/p_neg"] = float(prob[~y].sum())
        out.update(logit_histograms(y, prob, name))
    if ahead is not None:
        y, prob = columns[AHEAD_GROUP]
        for k in np.unique(ahead):
            at = ahead == k
            out.update(logit_histograms(y[at], prob[at], f"{AHEAD_GROUP}/k{k}"))
    return out


def histograms(counts: Mapping[str, float], prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """The pooled ``<prefix>/hist_pos`` and ``hist_neg`` counts, as arrays over ``BINS``."""
    return tuple(
        np.array([counts.get(f"{prefix}/hist_{side}/{j}", 0.0) for j in BINS])
        for side in ("pos", "neg")
    )


def histogram_auroc(counts: Mapping[str, float], prefix: str) -> float:
    """``binned_auroc`` of the pooled ``<prefix>/hist_pos|hist_neg`` counts."""
    return binned_auroc(*histograms(counts, prefix))


def histogram_recall_precision(counts: Mapping[str, float], prefix: str) -> tuple[float, float]:
    """Recall and precision at 0.5 from the pooled ``<prefix>`` histograms: the steps whose
    logit is 0 or above fire (a probability of exactly 0.5 fires here, not in ``confusion``).
    NaN where undefined."""
    positives, negatives = histograms(counts, prefix)
    tp, fp = positives[FIRING_BINS].sum(), negatives[FIRING_BINS].sum()
    recall = tp / positives.sum() if positives.sum() else float("nan")
    precision = tp / (tp + fp) if tp + fp else float("nan")
    return float(recall), float(precision)


def binned_auroc(positives: np.ndarray, negatives: np.ndarray) -> float:
    """AUROC from histograms over the same ordered bins: the chance that a random positive step
    ranks above a random negative one, ties within a bin counted half (NaN without both)."""
    total = positives.sum() * negatives.sum()
    if not total:
        return float("nan")
    below = np.cumsum(negatives) - negatives
    return float((positives * (below + 0.5 * negatives)).sum() / total)


def event_episode(model: WorldModel, env, seed: int, horizon: int) -> dict[str, float]:
    """Confusion counts of one held-out episode (``kept`` 0 when it has no collision)."""
    episode = risky_episode(env, seed, horizon)
    collided = bool(episode["events"][:, :2].any())
    if not collided:
        return {"kept": 0.0}
    truth, probability, ahead = predicted_events(model, episode, horizon)
    return {"kept": 1.0, **confusion(truth, probability, ahead=ahead)}


def scores(counts: Mapping[str, float]) -> dict[str, float]:
    """Accuracy, recall, precision, the mean predicted probability at steps with and without
    the event (``mean_p_pos``, ``mean_p_neg``: how far apart the model holds them, whatever the
    threshold) and the AUROC per group, and any collision's AUROC, recall and precision per step
    ahead, from pooled counts (NaN if undefined)."""
    out: dict[str, float] = {}
    for name in EVENT_GROUPS:
        tp, fp, fn, tn = (counts.get(f"{name}/{k}", 0.0) for k in ("tp", "fp", "fn", "tn"))
        total = tp + fp + fn + tn
        out[f"{name}/accuracy"] = (tp + tn) / total if total else float("nan")
        out[f"{name}/recall"] = tp / (tp + fn) if tp + fn else float("nan")
        out[f"{name}/precision"] = tp / (tp + fp) if tp + fp else float("nan")
        out[f"{name}/positives"] = tp + fn
        p_pos, p_neg = (counts.get(f"{name}/{k}", 0.0) for k in ("p_pos", "p_neg"))
        out[f"{name}/mean_p_pos"] = p_pos / (tp + fn) if tp + fn else float("nan")
        out[f"{name}/mean_p_neg"] = p_neg / (fp + tn) if fp + tn else float("nan")
        out[f"{name}/auroc"] = histogram_auroc(counts, name)
    for k in steps_ahead(counts):
        prefix = f"{AHEAD_GROUP}/k{k}"
        out[f"{AHEAD_GROUP}/auroc_k{k}"] = histogram_auroc(counts, prefix)
        recall, precision = histogram_recall_precision(counts, prefix)
        out[f"{AHEAD_GROUP}/recall_k{k}"], out[f"{AHEAD_GROUP}/precision_k{k}"] = recall, precision
    return out


def steps_ahead(counts: Mapping[str, float]) -> list[int]:
    """The steps ahead ``k`` that ``counts`` hold any-collision histograms of, in order."""
    start = f"{AHEAD_GROUP}/k"
    return sorted({int(key[len(start) :].split("/")[0]) for key in counts if key.startswith(start)})
