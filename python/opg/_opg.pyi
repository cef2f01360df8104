"""Type stubs of the native module ``opg._opg`` (crates/opg-py), checked against the built
module by ``python -m mypy.stubtest opg``."""

from os import PathLike
from typing import Any, Callable, Final, Iterable, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "OpgError",
    "FileFormatError",
    "ConfigError",
    "InputError",
    "HookError",
    "backproject",
    "backproject_labels",
    "transform_points",
    "segment_depth",
    "phrase_embedding",
    "Segment",
    "Mapper",
    "Map",
    "load_map",
    "Graph",
    "build",
    "load_graph",
    "Navigator",
    "Recording",
    "read_recording",
]

__version__: Final[str]

_ArrayLike = npt.ArrayLike
_Path = Union[str, PathLike[str]]
_Pose = Union[npt.ArrayLike, Tuple[npt.ArrayLike, npt.ArrayLike]]
_Points = npt.NDArray[np.float32]

class OpgError(Exception):
    """The root of opg's exceptions (I/O failures are raised as OSError)."""

class FileFormatError(OpgError):
    """A file is not what its format says (wrong magic, checksum, truncated, invalid)."""

class ConfigError(OpgError):
    """A configuration value is out of range or does not parse (unknown key, wrong type)."""

class InputError(OpgError):
    """Data handed in is unusable (shape, dtype, pose, feature dimension)."""

class HookError(OpgError):
    """A hook failed; the original exception is its ``__cause__``."""

def backproject(
    depth: _ArrayLike,
    masks: _ArrayLike,
    intrinsics: _ArrayLike,
    depth_scale: Optional[float] = None,
    depth_trunc: Optional[float] = None,
    stride: int = 1,
) -> list[_Points]:
    """Lifts masks of a depth image to ``(N_k, 3)`` float32 points in the camera optical frame."""

def backproject_labels(
    depth: _ArrayLike,
    labels: _ArrayLike,
    intrinsics: _ArrayLike,
    depth_scale: Optional[float] = None,
    depth_trunc: Optional[float] = None,
    stride: int = 1,
) -> Tuple[list[_Points], npt.NDArray[np.int64]]:
    """``backproject`` of an integer label image, with the labels (ascending, 0 = background)."""

def transform_points(points: _ArrayLike, pose: _ArrayLike) -> _Points:
    """Transforms ``(N, 3)`` points by a checked rigid 4 × 4 pose."""

def segment_depth(
    depth: _ArrayLike,
    intrinsics: _ArrayLike,
    world_from_camera: _ArrayLike,
    depth_scale: Optional[float] = None,
    config: Optional[dict[str, Any]] = None,
) -> Tuple[npt.NDArray[np.int32], npt.NDArray[np.bool_]]:
    """Model-free segmentation of a depth image: ``(labels (H, W) int32, structure (H, W) bool)``."""

def phrase_embedding(text: str) -> npt.NDArray[np.float32]:
    """The bundled all-MiniLM-L6-v2 vector of a phrase, ``(384,)`` float32."""

def load_map(path: _Path) -> Map:
    """Reads a ``.fused`` map file."""

@final
class Recording:
    """The frames of an opg recording, in order (``read_recording``): iterate it once."""

    @property
    def meta(self) -> dict[str, Any]: ...
    def __iter__(self) -> Recording: ...
    def __next__(self) -> dict[str, Any]: ...

def read_recording(path: _Path) -> Recording:
    """Opens an opg recording (``opg world record``'s MCAP file) to iterate its frames, each
    a dict ready for ``Mapper.add_frame``."""

@final
class Segment:
    """One segment of a frame: a mask's points (camera optical frame) and its feature."""

    def __new__(
        cls,
        points: _ArrayLike,
        feature: _ArrayLike,
        label: Optional[str] = None,
        caption: Optional[str] = None,
        confidence: float = 1.0,
        crop: Any = None,
    ) -> Segment: ...
    @property
    def points(self) -> _Points:
        """The ``(N, 3)`` float32 points."""
    @property
    def feature(self) -> npt.NDArray[np.float32]:
        """The ``(D,)`` float32 feature."""
    @property
    def label(self) -> Optional[str]:
        """The label, or None."""
    @property
    def caption(self) -> Optional[str]:
        """The caption, or None."""
    @property
    def confidence(self) -> float:
        """The confidence."""
    @property
    def crop(self) -> Any:
        """What stands for the segment's image crop (given by the caller), or None."""

@final
class Mapper:
    """The online mapper (paper §III-A): segments fused into objects frame by frame."""

    def __new__(cls, config: Optional[dict[str, Any]] = None) -> Mapper: ...
    @property
    def config(self) -> dict[str, Any]:
        """The configuration in use (every field)."""
    @property
    def frames(self) -> int:
        """Frames fed so far."""
    def add_frame(
        self,
        world_from_camera: _Pose,
        segments: Union[Sequence[Segment], Tuple[Sequence[_ArrayLike], _ArrayLike]],
        *,
        stamp: Optional[float] = None,
        stamp_ns: Optional[int] = None,
        world_from_base: Optional[_Pose] = None,
        structure_points: Optional[_ArrayLike] = None,
    ) -> None:
        """Feeds one frame."""
    def add_frames(self, frames: Iterable[dict[str, Any]]) -> int:
        """Feeds many frames (dicts with ``add_frame``'s argument names, e.g. ``read_recording``'s)
        in batches of 128, as ``opg map`` does; returns how many were fed."""
    def finish(
        self,
        source: str = "",
        *,
        caption_hook: Optional[Callable[[dict[str, Any]], Optional[Tuple[str, str]]]] = None,
    ) -> Map:
        """The fused map; the mapper cannot be fed afterwards."""

@final
class Map:
    """A fused map (the ``.fused`` file ``opg map`` writes)."""

    @staticmethod
    def load(path: _Path) -> Map:
        """Reads a ``.fused`` file."""
    @staticmethod
    def from_bytes(data: bytes) -> Map:
        """Reads a fused file's bytes."""
    @staticmethod
    def from_objects(
        points: Sequence[_ArrayLike],
        features: _ArrayLike,
        labels: Optional[Sequence[str]] = None,
        captions: Optional[Sequence[str]] = None,
        detection_counts: Optional[Sequence[int]] = None,
        structure_points: Optional[_ArrayLike] = None,
        trajectory: Optional[_ArrayLike] = None,
        source: str = "",
        config: Optional[dict[str, Any]] = None,
    ) -> Map:
        """A map of objects fused elsewhere (points, features, labels, captions, counts)."""
    def save(self, path: _Path) -> None:
        """Writes the ``.fused`` file atomically."""
    def to_bytes(self) -> bytes:
        """The fused file's bytes."""
    def __len__(self) -> int: ...
    @property
    def source(self) -> str:
        """What was mapped."""
    @property
    def mapper_config(self) -> dict[str, Any]:
        """The mapper configuration used."""
    @property
    def feature_dim(self) -> int:
        """The feature dimension."""
    @property
    def centroids(self) -> npt.NDArray[np.float64]:
        """``(M, 3)`` centroids."""
    @property
    def boxes(self) -> npt.NDArray[np.float64]:
        """``(M, 2, 3)`` boxes ``[min, max]``."""
    @property
    def point_counts(self) -> npt.NDArray[np.uint64]:
        """``(M,)`` fused point counts."""
    @property
    def detection_counts(self) -> npt.NDArray[np.uint32]:
        """``(M,)`` detections per object."""
    @property
    def features(self) -> npt.NDArray[np.float32]:
        """``(M, D)`` fused features."""
    @property
    def labels(self) -> list[str]:
        """Labels in id order."""
    @property
    def captions(self) -> list[str]:
        """Captions in id order."""
    @property
    def structure_points(self) -> _Points:
        """``(S, 3)`` structure points."""
    @property
    def stats(self) -> dict[str, int]:
        """The mapper's counts."""
    @property
    def frames(self) -> list[Tuple[int, int, list[int]]]:
        """Per frame: ``(frame_index, stamp_ns, object ids)``."""
    def object_points(self, i: int) -> _Points:
        """Object ``i``'s points."""

def build(
    map: Map,
    config: Optional[dict[str, Any]] = None,
    *,
    room_labeler: Optional[Callable[[list[str]], Union[str, Tuple[str, float]]]] = None,
    relation_labeler: Optional[
        Callable[[dict[str, Any], dict[str, Any], float], Union[None, str, Tuple[str, float]]]
    ] = None,
    caption_hook: Optional[Callable[[dict[str, Any]], Optional[Tuple[str, str]]]] = None,
) -> Graph:
    """Builds the object–path graph of a fused map (what ``opg build`` does)."""

def load_graph(path: _Path) -> Graph:
    """Reads a ``.opg`` graph file."""

@final
class Graph:
    """An object–path graph (the ``.opg`` file ``opg build`` writes)."""

    @staticmethod
    def load(path: _Path) -> Graph:
        """Reads a ``.opg`` file."""
    @staticmethod
    def from_bytes(data: bytes) -> Graph:
        """Reads a graph file's bytes."""
    def save(self, path: _Path) -> None:
        """Writes the ``.opg`` file atomically."""
    def to_bytes(self) -> bytes:
        """The graph file's bytes."""
    @property
    def rooms(self) -> list[dict[str, Any]]:
        """Rooms in id order: ``id``, ``label``, ``label_score``, ``centroid_xy_m``, ``area_m2``."""
    @property
    def objects(self) -> list[dict[str, Any]]:
        """Objects in id order: ``id``, ``label``, ``caption``, ``centroid``, ``bbox_min``,
        ``bbox_max``, ``volume_m3``, ``role``, ``room``, ``supporters``, ``goal_node``."""
    @property
    def nodes(self) -> list[dict[str, Any]]:
        """Navigation nodes in id order: ``id``, ``kind``, ``position_xy_m``, ``room``,
        ``snapshot_keypoints``."""
    @property
    def edges(self) -> list[dict[str, Any]]:
        """Navigation edges sorted by ``(a, b)``: ``a``, ``b``, ``length_m``."""
    @property
    def node_positions(self) -> npt.NDArray[np.float64]:
        """``(N, 2)`` node positions (m, world xy)."""
    @property
    def edge_index(self) -> npt.NDArray[np.uint32]:
        """``(E, 2)`` edge end node ids."""
    @property
    def edge_lengths(self) -> npt.NDArray[np.float64]:
        """``(E,)`` edge lengths (m)."""
    @property
    def room_centroids(self) -> npt.NDArray[np.float64]:
        """``(R, 2)`` room centroids (m, world xy)."""
    @property
    def object_centroids(self) -> npt.NDArray[np.float64]:
        """``(M, 3)`` object centroids (m, world)."""
    @property
    def object_boxes(self) -> npt.NDArray[np.float64]:
        """``(M, 2, 3)`` object boxes ``[min corner, max corner]``."""
    @property
    def object_features(self) -> npt.NDArray[np.float32]:
        """``(M, D)`` object features."""
    @property
    def room_labels(self) -> list[str]:
        """Room labels in id order."""
    @property
    def object_labels(self) -> list[str]:
        """Object labels in id order."""
    @property
    def nav_node_count(self) -> int:
        """Navigation nodes."""
    def query(
        self,
        text: str,
        top: int = 5,
        *,
        encoder: Optional[Callable[[str], Optional[npt.ArrayLike]]] = None,
    ) -> list[dict[str, Any]]:
        """Open-vocabulary object query, best match first."""
    def route(
        self,
        start: Union[int, Tuple[float, float], Sequence[float]],
        goal: Union[int, str],
        *,
        algorithm: str = "astar",
    ) -> dict[str, Any]:
        """The shortest route from a node or an ``(x, y)`` position to a node or the goal node
        of a text query's best match, as ``opg route --json``."""
    def route_to_object(self, start_node: int, object_id: int, *, algorithm: str = "astar") -> dict[str, Any]:
        """The shortest route from a node to an object's goal node, as ``opg route --json``."""
    def localize(self, observation: Union[dict[str, Any], str], top: int = 5) -> list[dict[str, Any]]:
        """Node localisation of an observation: the matches of ``opg localize --json``."""
    def to_networkx(self) -> Any:
        """The graph as a ``networkx.Graph`` (node-link JSON of ``opg export``)."""
    @staticmethod
    def from_node_link(doc: Union[dict[str, Any], str]) -> Graph:
        """Reads a node-link document (``to_node_link``, ``opg export --format json``)."""
    def to_node_link(self) -> dict[str, Any]:
        """The node-link document ``opg export --format json`` writes."""

@final
class Navigator:
    """Drives a robot along the graph by semantic visual servoing: localise, route, servo."""

    def __new__(cls, graph: Graph, config: Optional[dict[str, Any]] = None) -> Navigator: ...
    def start_at(self, node: int) -> None:
        """Starts the next run at a node."""
    def start_unknown(self) -> None:
        """Starts the next run by localising."""
    def set_goal_node(self, node: int) -> int:
        """Sets the goal node; returns it."""
    def set_goal_object(self, object_id: int) -> int:
        """Sets the goal to an object's goal node; returns that node."""
    def step(
        self,
        observation: Union[dict[str, Any], str],
        odom_delta: Optional[Tuple[float, float, float]] = None,
        dt: float = 0.1,
        scan: Optional[Sequence[Tuple[float, Optional[float]]]] = None,
    ) -> dict[str, Any]:
        """One control step: twist, state, current node, route, events; ``scan``: a wall
        scan's ``(bearing_rad, range_m or None)`` pairs (base frame)."""
    @property
    def goal(self) -> Optional[int]:
        """The goal node."""
    @property
    def current_node(self) -> Optional[int]:
        """The node the robot is at or last passed."""
    @property
    def route(self) -> list[int]:
        """The current route's nodes."""
    @property
    def state(self) -> dict[str, Any]:
        """The state."""
    @property
    def done(self) -> bool:
        """Whether the run is over."""
    @property
    def relocalisations(self) -> int:
        """Re-localisations in this run."""
    @property
    def config(self) -> dict[str, Any]:
        """The configuration."""
