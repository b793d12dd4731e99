"""Validated configs of object loading and preparation (one per stage part)."""

from __future__ import annotations

import dataclasses
from typing import Literal

from synmandex.config import Config, require_in_range, require_positive
from synmandex.errors import ConfigError

Units = Literal["m", "cm", "mm", "in"]
UNIT_SCALE: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


@dataclasses.dataclass(frozen=True)
class LoadConfig(Config):
    """How a user mesh is read, scaled, checked and repaired.

    Attributes:
        units: the unit of the file's coordinates; the loader converts to metres.
        scale: an extra factor applied after the unit conversion.
        max_extent_m: larger objects are rejected (a hint about units is given).
        min_extent_m: smaller objects are rejected.
        repair: ``"auto"`` repairs non-watertight, non-manifold or self-intersecting meshes
            (hole filling, then a winding-number remesh) and reports it; ``"never"`` raises.
        remesh_cells: grid cells along the longest side for the remesh.
        max_remesh_bbox_change: the remesh is rejected as unsafe if a bounding-box side
            changes by more than this fraction.
        max_remesh_volume_change: the remesh is rejected as unsafe if its volume differs from
            the volume inside the input (exact winding number > 1/2 on a grid) by more than
            this fraction (beyond the half-cell growth of an open sheet).
        recentre_beyond_m: a mesh whose bounding-box centre lies farther than this from its
            origin is moved so that the centre is the origin, and the shift is reported
            (``None`` keeps the file's origin).
        max_origin_offset_m: a mesh whose bounding-box centre lies farther than this from its
            origin is refused: its coordinates have lost precision in the file (a float32 STL
            keeps about 7 digits, 1 mm at 10 km).
        max_input_faces: a file with more triangles is refused before any work.
        max_faces: a mesh with more triangles after repair is simplified to at most this many
            (``decimate=True``, reported) or refused (``decimate=False``).
        decimate: what to do with a mesh over ``max_faces``.
    """

    units: Units = "m"
    scale: float = 1.0
    max_extent_m: float = 2.0
    min_extent_m: float = 0.005
    repair: Literal["auto", "never"] = "auto"
    remesh_cells: int = 96
    max_remesh_bbox_change: float = 0.1
    max_remesh_volume_change: float = 0.2
    recentre_beyond_m: float | None = 1.0
    max_origin_offset_m: float = 1e4
    max_input_faces: int = 5_000_000
    max_faces: int = 200_000
    decimate: bool = True

    def __post_init__(self) -> None:
        if self.units not in UNIT_SCALE:
            raise ConfigError(f"units must be one of {sorted(UNIT_SCALE)}, got units={self.units!r}")
        require_positive("scale", self.scale)
        require_positive("max_extent_m", self.max_extent_m)
        require_positive("min_extent_m", self.min_extent_m)
        if self.min_extent_m >= self.max_extent_m:
            raise ConfigError(
                f"need min_extent_m < max_extent_m, got {self.min_extent_m=}, {self.max_extent_m=}"
            )
        if not isinstance(self.remesh_cells, int) or not 16 <= self.remesh_cells <= 512:
            raise ConfigError(f"remesh_cells must be an integer in [16, 512], got {self.remesh_cells=}")
        require_in_range("max_remesh_bbox_change", self.max_remesh_bbox_change, 0.0, 1.0)
        require_in_range("max_remesh_volume_change", self.max_remesh_volume_change, 0.0, 1.0)
        if self.recentre_beyond_m is not None:
            require_positive("recentre_beyond_m", self.recentre_beyond_m)
        require_positive("max_origin_offset_m", self.max_origin_offset_m)
        for name in ("max_input_faces", "max_faces"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 4:
                raise ConfigError(f"{name} must be an integer >= 4, got {name}={value!r}")
        if self.max_faces > self.max_input_faces:
            raise ConfigError(
                f"need max_faces <= max_input_faces, got {self.max_faces=}, {self.max_input_faces=}"
            )


@dataclasses.dataclass(frozen=True)
class SDFConfig(Config):
    """The signed-distance grid.

    The spacing is ``longest side / target_cells`` clipped to ``[min_spacing_m,
    max_spacing_m]``; the grid is padded by ``padding_m`` on every side. Exact distances
    (libigl) are computed at every grid node within ``exact_band_m`` of the surface; nodes
    further away take values interpolated from a grid ``coarse_factor`` times coarser.
    """

    target_cells: int = 48
    min_spacing_m: float = 0.002
    max_spacing_m: float = 0.003
    padding_m: float = 0.03
    exact_band_m: float = 0.03
    coarse_factor: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.target_cells, int) or not 8 <= self.target_cells <= 1024:
            raise ConfigError(f"target_cells must be an integer in [8, 1024], got {self.target_cells=}")
        require_positive("min_spacing_m", self.min_spacing_m)
        require_positive("max_spacing_m", self.max_spacing_m)
        if self.min_spacing_m > self.max_spacing_m:
            raise ConfigError(
                f"need min_spacing_m <= max_spacing_m, got {self.min_spacing_m=}, {self.max_spacing_m=}"
            )
        require_positive("padding_m", self.padding_m)
        require_positive("exact_band_m", self.exact_band_m)
        if not isinstance(self.coarse_factor, int) or not 1 <= self.coarse_factor <= 16:
            raise ConfigError(f"coarse_factor must be an integer in [1, 16], got {self.coarse_factor=}")


@dataclasses.dataclass(frozen=True)
class ConvexConfig(Config):
    """Convex decomposition for collision (MuJoCo geoms).

    ``method="coacd"`` runs CoACD with these settings; ``"hull"`` uses the single convex hull
    (cheap, exact only for convex objects; used by fast tests). The defaults trade CoACD's
    search depth for speed (a few seconds per object on two cores); ``threshold`` is CoACD's
    concavity limit relative to the bounding-box diagonal.
    """

    method: Literal["coacd", "hull"] = "coacd"
    threshold: float = 0.1
    max_parts: int = 16
    max_hull_vertices: int = 64
    preprocess_resolution: int = 50
    resolution: int = 500
    mcts_iterations: int = 20
    mcts_max_depth: int = 1
    mcts_nodes: int = 5
    seed: int = 0
    timeout_s: float = 300.0

    def __post_init__(self) -> None:
        if self.method not in ("coacd", "hull"):
            raise ConfigError(f"method must be 'coacd' or 'hull', got method={self.method!r}")
        require_in_range("threshold", self.threshold, 0.01, 1.0)
        require_positive("timeout_s", self.timeout_s)
        for name in (
            "max_parts", "max_hull_vertices", "preprocess_resolution", "resolution",
            "mcts_iterations", "mcts_max_depth", "mcts_nodes",
        ):  # fmt: skip
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {name}={value!r}")


@dataclasses.dataclass(frozen=True)
class ObjectPrepConfig(Config):
    """Everything :func:`~synmandex.objects.prepare_object` computes, and how.

    Attributes:
        density_kg_m3: ``None`` uses the library class's density (or 500 kg/m^3 for meshes).
        n_surface_samples: surface points (with normals) stored with the object.
        n_check_points: points within 2 cm of the surface used to measure the SDF error
            against exact distances (0 skips the check).
        max_stable_poses: the most probable resting poses kept.
        stable_margin_m: the centre of mass must project this far inside a support polygon.
        seed: seeds surface sampling and the SDF check.
    """

    sdf: SDFConfig = dataclasses.field(default_factory=SDFConfig)
    convex: ConvexConfig = dataclasses.field(default_factory=ConvexConfig)
    density_kg_m3: float | None = None
    n_surface_samples: int = 4096
    n_check_points: int = 1000
    max_stable_poses: int = 8
    stable_margin_m: float = 0.001
    seed: int = 0

    def __post_init__(self) -> None:
        if self.density_kg_m3 is not None:
            require_positive("density_kg_m3", self.density_kg_m3)
        if not isinstance(self.n_surface_samples, int) or self.n_surface_samples < 1:
            raise ConfigError(f"n_surface_samples must be an integer >= 1, got {self.n_surface_samples=}")
        if not isinstance(self.n_check_points, int) or self.n_check_points < 0:
            raise ConfigError(f"n_check_points must be an integer >= 0, got {self.n_check_points=}")
        if not isinstance(self.max_stable_poses, int) or self.max_stable_poses < 1:
            raise ConfigError(f"max_stable_poses must be an integer >= 1, got {self.max_stable_poses=}")
        require_in_range("stable_margin_m", self.stable_margin_m, 0.0, 0.05)
