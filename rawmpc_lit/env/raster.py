"""Ego-aligned bird's-eye-view rasteriser (the paper's visual input ``I_t``, DESIGN §2).

The static scene (drivable surface, lane markings) is rasterised once per road network into
world-aligned tiles at a finer resolution (``tile_resolution``); each frame then samples those
tiles at the ego-aligned cell centres with one gather. Moving things (vehicles, obstacles, the ego)
are drawn per frame as oriented rectangles with numpy outer operations over (object, cell) pairs.
No Python loop runs over cells.

Image layout: row 0 is the farthest cell ahead of the ego, rows go backwards; column 0 is on the
ego's left. Cell ``(r, c)`` has its centre at ``x_fwd = ahead - (r + 0.5) * res`` and
``y_right = -cols * res / 2 + (c + 0.5) * res`` in the ego frame (``y_right`` points to the ego's
right, highway-env's lateral axis).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import RoadNetwork

from rawmpc_lit.env import geometry

# Semantic classes of ``seg`` (later entries are drawn on top of earlier ones).
SEG_CLASSES: tuple[str, ...] = ("off_road", "road", "marking", "vehicle", "ego", "obstacle")
OFF_ROAD, ROAD, MARKING, VEHICLE, EGO, OBSTACLE = range(len(SEG_CLASSES))

BEV_CHANNELS: tuple[str, ...] = ("road", "marking", "vehicles", "ego", "obstacles")
VELOCITY_CHANNELS: tuple[str, ...] = ("velocity_forward", "velocity_right")
VELOCITY_SCALE = 40.0
"""Velocities are divided by this (highway-env's ``Vehicle.MAX_SPEED``) into [-1, 1]."""


@dataclass(frozen=True)
class RasterSpec:
    """Size and resolution of the BEV raster."""

    rows: int = 64
    cols: int = 64
    resolution: float = 1.0
    ahead: float = 40.0
    """Metres covered in front of the ego; ``rows * resolution - ahead`` are covered behind."""
    velocity_channels: bool = False
    tile_resolution: float = 0.25

    def __post_init__(self) -> None:
        if self.rows <= 0 or self.cols <= 0:
            raise ValueError(f"raster size must be positive, got {self.rows}x{self.cols}")
        if self.resolution <= 0 or self.tile_resolution <= 0:
            raise ValueError("raster and tile resolutions must be positive")
        if not 0 < self.ahead <= self.rows * self.resolution:
            raise ValueError(
                f"ahead={self.ahead} must lie in (0, rows*resolution={self.rows * self.resolution}]"
            )

    @classmethod
    def from_config(cls, observation: Mapping[str, object]) -> RasterSpec:
        """The raster an env with this ``observation`` config draws: keys that are not the
        raster's (such as an observation ``type``) are left out, and missing ones take the
        scenarios' defaults, ``DEFAULT_SENSOR``'s (as the env does)."""
        names = {f.name for f in fields(cls)}
        return replace(DEFAULT_SENSOR, **{k: v for k, v in observation.items() if k in names})

    @property
    def channels(self) -> tuple[str, ...]:
        return BEV_CHANNELS + (VELOCITY_CHANNELS if self.velocity_channels else ())

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(channels, rows, cols)`` of a BEV frame."""
        return len(self.channels), self.rows, self.cols

    def pixel_coordinates(self, forward, right):
        """Ego-frame points [m] (``forward``, ``right``: numpy arrays or torch tensors) ->
        fractional ``(row, col)``, cell centres at whole numbers (the layout above)."""
        row = (self.ahead - forward) / self.resolution - 0.5
        col = (right + self.cols * self.resolution / 2) / self.resolution - 0.5
        return row, col

    def cell_centres(self) -> np.ndarray:
        """Cell centres in the ego frame, shape ``(rows, cols, 2)`` as ``(x_fwd, y_right)``."""
        x = self.ahead - (np.arange(self.rows) + 0.5) * self.resolution
        y = -self.cols * self.resolution / 2 + (np.arange(self.cols) + 0.5) * self.resolution
        return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


DEFAULT_SENSOR = RasterSpec(velocity_channels=True)
"""The scenarios' raster where their config does not say otherwise: the five BEV channels and the
two of relative velocity (a single frame then shows which way each vehicle moves)."""


def network_fingerprint(network: RoadNetwork) -> str:
    """A stable hash of a road network's geometry (the tile cache key)."""
    lanes = [
        (frm, to, idx, lane.to_config())
        for frm, tos in network.graph.items()
        for to, lane_list in tos.items()
        for idx, lane in enumerate(lane_list)
    ]
    return hashlib.sha1(json.dumps(lanes, sort_keys=True, default=str).encode()).hexdigest()


def network_lanes(network: RoadNetwork) -> list[AbstractLane]:
    return [lane for tos in network.graph.values() for ls in tos.values() for lane in ls]


SURFACE_BIT, MARKING_BIT = np.uint8(1), np.uint8(2)


@dataclass
class TileMap:
    """World-aligned raster of the static scene: bit 0 drivable surface, bit 1 painted marking."""

    origin: np.ndarray
    resolution: float
    bits: np.ndarray

    @classmethod
    def build(cls, lanes: Sequence[AbstractLane], resolution: float, marking_half_width: float):
        margin = 2.0 * marking_half_width
        bounds = np.array([geometry.lane_bounds(lane, margin) for lane in lanes])
        origin = bounds[:, :2].min(axis=0)
        shape_xy = np.ceil((bounds[:, 2:].max(axis=0) - origin) / resolution).astype(int) + 1
        bits = np.zeros((shape_xy[1], shape_xy[0]), dtype=np.uint8)
        for lane, (x0, y0, x1, y1) in zip(lanes, bounds, strict=True):
            ix0, iy0 = np.floor((np.array([x0, y0]) - origin) / resolution).astype(int)
            ix1, iy1 = np.ceil((np.array([x1, y1]) - origin) / resolution).astype(int)
            xs = origin[0] + (np.arange(ix0, ix1) + 0.5) * resolution
            ys = origin[1] + (np.arange(iy0, iy1) + 0.5) * resolution
            pts = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)
            lon, lat = geometry.local_coordinates(lane, pts)
            window = bits[iy0:iy1, ix0:ix1]
            window |= geometry.on_lane(lane, lon, lat).astype(np.uint8) * SURFACE_BIT
            window |= (
                geometry.marking_mask(lane, lon, lat, marking_half_width).astype(np.uint8)
                * MARKING_BIT
            )
        return cls(origin=origin, resolution=resolution, bits=bits)

    def sample(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest-tile lookup of (surface, marking) at world ``points`` (shape ``(N, 2)``)."""
        rows, cols = self.bits.shape
        idx = np.floor((points - self.origin) / self.resolution).astype(np.intp)
        ix, iy = idx[:, 0], idx[:, 1]
        inside = (ix >= 0) & (iy >= 0) & (ix < cols) & (iy < rows)
        bits = np.where(inside, self.bits.ravel()[np.where(inside, iy * cols + ix, 0)], 0)
        return (bits & SURFACE_BIT).astype(bool), (bits & MARKING_BIT).astype(bool)


_TILE_CACHE: dict[tuple[str, float, float], TileMap] = {}
_TILE_CACHE_SIZE = 16


def tiles_for(network: RoadNetwork, spec: RasterSpec) -> TileMap:
    """The tile map of a network, built once per process for each distinct geometry."""
    # Wide enough that every line hits at least one cell of the coarser raster (see README).
    half_width = 0.5 * spec.resolution + 0.71 * spec.tile_resolution
    key = (network_fingerprint(network), spec.tile_resolution, half_width)
    if key not in _TILE_CACHE:
        if len(_TILE_CACHE) >= _TILE_CACHE_SIZE:
            _TILE_CACHE.pop(next(iter(_TILE_CACHE)))
        _TILE_CACHE[key] = TileMap.build(network_lanes(network), spec.tile_resolution, half_width)
    return _TILE_CACHE[key]


@dataclass(frozen=True)
class Boxes:
    """Oriented rectangles to draw (struct of arrays, world frame)."""

    position: np.ndarray
    """``(V, 2)``"""
    heading: np.ndarray
    """``(V,)``"""
    length: np.ndarray
    width: np.ndarray
    velocity: np.ndarray
    """``(V, 2)``"""

    @classmethod
    def empty(cls) -> Boxes:
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 2)))

    @classmethod
    def of(cls, objects: Sequence) -> Boxes:
        """Boxes of highway-env road objects (anything with position, heading, LENGTH, WIDTH)."""
        if not objects:
            return cls.empty()
        heading = np.array([o.heading for o in objects], dtype=float)
        speed = np.array([o.speed for o in objects], dtype=float)
        return cls(
            position=np.array([o.position for o in objects], dtype=float),
            heading=heading,
            length=np.array([o.LENGTH for o in objects], dtype=float),
            width=np.array([o.WIDTH for o in objects], dtype=float),
            velocity=speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1),
        )

    def __len__(self) -> int:
        return len(self.heading)

    def select(self, keep: np.ndarray) -> Boxes:
        return Boxes(
            self.position[keep],
            self.heading[keep],
            self.length[keep],
            self.width[keep],
            self.velocity[keep],
        )


@dataclass
class Frame:
    bev: np.ndarray
    """``(C, rows, cols)`` float32 in [0, 1] (velocity channels in [-1, 1])."""
    seg: np.ndarray
    """``(rows, cols)`` uint8 class map (``SEG_CLASSES``)."""


class BEVRasterizer:
    """Draws an ego-aligned BEV frame and its semantic class map."""

    def __init__(self, spec: RasterSpec) -> None:
        self.spec = spec
        self._centres = spec.cell_centres().reshape(-1, 2)
        behind = spec.rows * spec.resolution - spec.ahead
        self._view_centre = np.array([(spec.ahead - behind) / 2, 0.0])
        self._view_half = np.array(
            [spec.rows * spec.resolution / 2, spec.cols * spec.resolution / 2]
        )
        self._ego_masks: dict[tuple[float, float], np.ndarray] = {}

    def _ego_mask(self, length: float, width: float) -> np.ndarray:
        """The ego's own footprint: always the same cells, at the origin of its frame."""
        key = (length, width)
        if key not in self._ego_masks:
            c = self._centres
            self._ego_masks[key] = (np.abs(c[:, 0]) <= length / 2) & (np.abs(c[:, 1]) <= width / 2)
        return self._ego_masks[key]

    def _in_view(self, boxes: Boxes, ego_position: np.ndarray, rotation: np.ndarray):
        """Boxes that may cover a cell, with their centres in the ego frame."""
        local = (boxes.position - ego_position) @ rotation
        reach = self._view_half + 0.5 * np.hypot(boxes.length, boxes.width)[:, None]
        keep = np.all(np.abs(local - self._view_centre) <= reach, axis=1)
        return boxes.select(keep), local[keep]

    def _cover(self, boxes: Boxes, local: np.ndarray, ego_heading: float) -> np.ndarray:
        """``(V, N)``: whether box ``v`` covers the centre of cell ``n``."""
        if not len(boxes):
            return np.zeros((0, self._centres.shape[0]), dtype=bool)
        rel = boxes.heading - ego_heading
        c, s = np.cos(rel)[:, None], np.sin(rel)[:, None]
        dx = self._centres[None, :, 0] - local[:, 0, None]
        dy = self._centres[None, :, 1] - local[:, 1, None]
        return (np.abs(dx * c + dy * s) <= boxes.length[:, None] / 2) & (
            np.abs(dy * c - dx * s) <= boxes.width[:, None] / 2
        )

    def render(
        self,
        tiles: TileMap,
        ego_position: np.ndarray,
        ego_heading: float,
        ego_size: tuple[float, float],
        ego_velocity: np.ndarray,
        vehicles: Boxes,
        obstacles: Boxes,
        sensing_range: float | None = None,
    ) -> Frame:
        """The frame around the ego. ``bev`` shows only the boxes within ``sensing_range`` of the
        ego; ``seg`` (the ground-truth label) shows them all."""
        spec = self.spec
        fwd = np.array([np.cos(ego_heading), np.sin(ego_heading)])
        right = np.array([-fwd[1], fwd[0]])
        rotation = np.stack([fwd, right], axis=1)  # world -> (fwd, right) by ``v @ rotation``
        road, marking = tiles.sample(ego_position + self._centres @ rotation.T)

        vehicles, veh_local = self._in_view(vehicles, ego_position, rotation)
        obstacles, obs_local = self._in_view(obstacles, ego_position, rotation)
        veh_cover = self._cover(vehicles, veh_local, ego_heading)
        obs_cover = self._cover(obstacles, obs_local, ego_heading)
        veh_seen = _seen(veh_local, sensing_range)
        veh_label, obs_label = veh_cover.any(axis=0), obs_cover.any(axis=0)
        veh_mask = veh_cover[veh_seen].any(axis=0)
        obs_mask = obs_cover[_seen(obs_local, sensing_range)].any(axis=0)
        ego_mask = self._ego_mask(*ego_size)

        layers = [road, marking, veh_mask, ego_mask, obs_mask]
        if spec.velocity_channels:
            vel = np.zeros((len(road), 2))
            if veh_mask.any():
                seen_cover = veh_cover[veh_seen]
                last = len(seen_cover) - 1 - np.argmax(seen_cover[::-1], axis=0)  # topmost box
                rel = (vehicles.velocity[veh_seen] - ego_velocity) @ rotation / VELOCITY_SCALE
                vel = rel[last] * veh_mask[:, None]
            layers += [np.clip(vel[:, 0], -1, 1), np.clip(vel[:, 1], -1, 1)]
        bev = np.stack(layers).astype(np.float32).reshape(-1, spec.rows, spec.cols)

        seg = road.astype(np.uint8)  # OFF_ROAD = 0, ROAD = 1
        seg[marking] = MARKING
        seg[veh_label] = VEHICLE
        seg[obs_label] = OBSTACLE
        seg[ego_mask] = EGO
        return Frame(bev=bev, seg=seg.reshape(spec.rows, spec.cols))


def _seen(local: np.ndarray, sensing_range: float | None) -> np.ndarray:
    """Which boxes (centres in the ego frame) lie within the sensing range."""
    if sensing_range is None:
        return np.ones(len(local), dtype=bool)
    return np.hypot(local[:, 0], local[:, 1]) <= sensing_range
