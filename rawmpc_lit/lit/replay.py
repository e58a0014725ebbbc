"""Replay buffer of interaction frames, sampled as windows that never cross an episode boundary.

Frames are stored in arrival order in a ring of ``capacity`` slots (the oldest are overwritten).
Each slot holds one observation (``bev`` as float16, ``seg``, ``ego``), the ``events`` that
happened on the way into it, the ``action`` executed from it, and the id of its episode. A window
of ``length`` consecutive slots is valid when all of them belong to one episode, in order; the
last frame of a window needs no action. Episodes may arrive in pieces (online collection stops
mid-episode); a piece continues its episode when it carries the same id.

Windows may also be padded (``padded_history``): anchored on any frame with a next one as their
current step, their history repeats the episode's first frame before its start (with zero
actions, as the agent's history does at an episode's start) and their future repeats its last
frame past its end; ``mask`` marks the frames at their own place, and losses leave the padded
future out. A collision ends an episode, and most do early: without padding, an episode shorter
than a window gives no window at all, and in a longer one the collision is a target only at the
last step of the horizon.

Episodes may be held out (``add(..., held_out=True)``): their windows are sampled only when asked
for (``held_out=True``, the world model's validation); every other sample leaves them out. A
window never crosses an episode, so none mixes the two.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.lit.windows import clamped_offsets

SAVE_COMPRESSLEVEL = 3
"""zlib's level for ``ReplayBuffer.save``: on a laptop buffer's filled slots its default, 6,
takes 2.3 times as long for a file 0.6 times the size."""


class ReplayBuffer:
    def __init__(
        self,
        capacity: int,
        bev_shape: tuple[int, int, int] = DEFAULT_SENSOR.shape,
        ego_size: int = 7,
    ) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        self.bev = np.zeros((capacity, *bev_shape), dtype=np.float16)
        self.seg = np.zeros((capacity, *bev_shape[1:]), dtype=np.uint8)
        self.ego = np.zeros((capacity, ego_size), dtype=np.float32)
        self.events = np.zeros((capacity, len(EVENT_TYPES)), dtype=np.float32)
        self.actions = np.zeros((capacity, 3), dtype=np.float32)
        self.episode = np.full(capacity, -1, dtype=np.int64)
        self.step = np.full(capacity, -1, dtype=np.int64)
        self.warmup = np.zeros(capacity, dtype=bool)
        self.held_out = np.zeros(capacity, dtype=bool)
        self._next = 0
        self._size = 0
        self._last_step: dict[int, int] = {}

    def __len__(self) -> int:
        return self._size

    _ARRAYS = ("bev", "seg", "ego", "events", "actions", "episode", "step", "warmup", "held_out")

    def last_steps(self) -> np.ndarray:
        """``(episodes, 2)``: each episode's id and the step of its last frame added so far."""
        return np.array(sorted(self._last_step.items()), dtype=np.int64).reshape(-1, 2)

    def save(self, path: Path) -> None:
        """Write the buffer to ``path`` (``.npz``), atomically: only the filled slots, deflated at
        ``SAVE_COMPRESSLEVEL``. The world-model stage writes it after every collection. A laptop
        buffer (3K frames in 10K slots) takes 1.9 MB and saves in a sixth to a ninth of the time
        every slot at zlib's default level took, which was 1.5 MB (``python -m rawmpc_lit.bench
        buffer``)."""
        path = Path(path)
        tmp = path.with_suffix(".tmp.npz")
        arrays = {
            "meta": np.array([self._next, self._size, self.capacity]),
            "last": self.last_steps(),
            **{k: getattr(self, k)[: self._size] for k in self._ARRAYS},
        }
        with zipfile.ZipFile(
            tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=SAVE_COMPRESSLEVEL
        ) as archive:
            for name, array in arrays.items():
                with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.ascontiguousarray(array))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> ReplayBuffer:
        """A buffer as ``save`` wrote it (or as it was written before saves kept only the filled
        slots: every slot, and ``meta`` without the capacity; or before episodes could be held
        out: none is)."""
        with np.load(path) as data:
            meta = [int(v) for v in data["meta"]]
            capacity = meta[2] if len(meta) > 2 else len(data["bev"])
            buffer = cls(capacity, data["bev"].shape[1:], data["ego"].shape[1])
            for key in cls._ARRAYS:
                if key not in data:  # held_out, in a buffer saved before it was kept
                    continue
                stored = data[key]
                getattr(buffer, key)[: len(stored)] = stored
            buffer._next, buffer._size = meta[:2]
            buffer._last_step = {int(e): int(s) for e, s in data["last"]}
        return buffer

    def add(
        self,
        episode_id: int,
        frames: Mapping[str, np.ndarray],
        warmup: bool = False,
        held_out: bool = False,
    ) -> None:
        """Append consecutive frames of one episode.

        ``frames``: ``bev`` ``(T, C, H, W)``, ``seg`` ``(T, H, W)``, ``ego`` ``(T, 7)``, ``events``
        ``(T, alpha)`` and ``actions`` ``(T, 3)`` (the action taken from each frame; the last may
        be anything when the episode ends there). Warm-up clips (logged by the IDM/MOBIL driver)
        are stored with all-zero event targets, as in the paper (Sec. 3.2.1). ``held_out``: the
        episode's windows are for validation only (give every piece of an episode the same).
        """
        count = len(frames["bev"])
        for key in ("seg", "ego", "events", "actions"):
            if len(frames[key]) != count:
                raise ValueError(f"frames[{key!r}] has {len(frames[key])} rows, bev has {count}")
        first_step = self._last_step.get(episode_id, -1) + 1
        slots = (self._next + np.arange(count)) % self.capacity
        self.bev[slots] = frames["bev"]
        self.seg[slots] = frames["seg"]
        self.ego[slots] = frames["ego"]
        self.events[slots] = 0.0 if warmup else frames["events"]
        self.actions[slots] = frames["actions"]
        self.episode[slots] = episode_id
        self.step[slots] = first_step + np.arange(count)
        self.warmup[slots] = warmup
        self.held_out[slots] = held_out
        self._last_step[episode_id] = first_step + count - 1
        self._next = int((self._next + count) % self.capacity)
        self._size = min(self._size + count, self.capacity)

    def _reach(self, steps: int, direction: int) -> tuple[np.ndarray, np.ndarray]:
        """Every stored slot, oldest first, and how many of the ``steps`` frames after it
        (``direction`` 1) or before it (-1) follow on in its episode, in order."""
        count = self._size
        oldest = (self._next - count) % self.capacity
        position = np.arange(count)
        slots = (oldest + position) % self.capacity
        offsets = direction * np.arange(1, steps + 1)
        other = (slots[:, None] + offsets) % self.capacity
        stored = (position[:, None] + offsets >= 0) & (position[:, None] + offsets < count)
        follows = (self.episode[other] == self.episode[slots, None]) & (
            self.step[other] == self.step[slots, None] + offsets
        )
        return slots, np.cumprod(follows & stored, axis=1).sum(axis=1)

    def _anchors(
        self, length: int, lead: int, warmup_only: bool, held_out: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Slots that anchor a window (at position ``lead - 1``) and the frames of their episode
        before and after them that it may use, in held-out episodes or in the others."""
        slots, after = self._reach(length - lead, 1)
        before = self._reach(lead - 1, -1)[1]
        keep = after >= (length - 1 if lead == 1 else min(1, length - lead))
        # History padding stands for the start of an episode, not for frames the ring overwrote.
        keep &= (before >= lead - 1) | (self.step[(slots - before) % self.capacity] == 0)
        if warmup_only:
            keep &= self.warmup[slots]
        keep &= self.held_out[slots] == held_out
        return slots[keep], before[keep], after[keep]

    def window_count(
        self, length: int, padded_history: int | None = None, held_out: bool = False
    ) -> int:
        """How many windows ``sample`` draws from (with these arguments)."""
        lead = 1 if padded_history is None else padded_history
        return len(self._anchors(length, lead, False, held_out)[0])

    def valid_starts(
        self, length: int, warmup_only: bool = False, held_out: bool = False
    ) -> np.ndarray:
        """Slots where a window of ``length`` frames of one episode, in order, begins (only in
        warm-up clips, if asked; in held-out episodes if ``held_out``, else in the others)."""
        return self._anchors(length, 1, warmup_only, held_out)[0]

    def sample(
        self,
        batch: int,
        length: int,
        rng: np.random.Generator,
        warmup_only: bool = False,
        padded_history: int | None = None,
        held_out: bool = False,
    ) -> dict[str, torch.Tensor]:
        """``batch`` windows of ``length`` frames, uniformly over the valid ones, with their
        ``mask`` ``(batch, length)`` and the ``slot`` of each frame ``(batch, length)``.
        ``padded_history``: padded windows with this many history frames, anchored on every frame
        that has a next one (every frame when the window is history only); otherwise only windows
        of consecutive frames. ``held_out``: windows of the held-out episodes, not the others."""
        lead = 1 if padded_history is None else padded_history
        if not 1 <= lead <= length:
            raise ValueError(f"padded_history must be in [1, {length}], got {padded_history}")
        anchors, before, after = self._anchors(length, lead, warmup_only, held_out)
        if not len(anchors):
            kind = "held-out" if held_out else "training"
            raise ValueError(
                f"no window of {length} frames in the buffer's {kind} episodes "
                f"({self._size} frames)"
            )
        chosen = rng.choice(len(anchors), size=batch, replace=len(anchors) < batch)
        offsets, mask, acting = clamped_offsets(before[chosen], after[chosen], lead, length)
        window = (anchors[chosen, None] + offsets) % self.capacity
        return {
            "bev": torch.from_numpy(self.bev[window].astype(np.float32)),
            "seg": torch.from_numpy(self.seg[window].astype(np.int64)),
            "ego": torch.from_numpy(self.ego[window]),
            "events": torch.from_numpy(self.events[window] * mask[..., None]),
            "actions": torch.from_numpy(self.actions[window[:, :-1]] * acting[..., None]),
            "mask": torch.from_numpy(mask),
            "slot": torch.from_numpy(window),
        }
