"""opg — object–path graphs for open-vocabulary navigation, from Python.

numpy in and out: lift masks of RGB-D frames to points (``backproject``), map segments into
objects (``Mapper`` → ``Map``, the ``.fused`` file ``opg map`` writes), build the object–path
graph (``build`` → ``Graph``, the ``.opg`` file ``opg build`` writes), query it in text, route
and localise on it, export it to networkx, and drive on it (``Navigator``);
read RGB-D datasets (``opg.datasets``: TUM RGB-D, Replica, ScanNet) and opg recordings
(``read_recording``); run the whole chain from images (``map_rgbd``, ``python -m opg
map-rgbd``: frames → segments → mapping → graph, with a model-free segmenter
``segment_depth`` and the bundled phrase vectors ``phrase_embedding``); import a
ConceptGraphs map (``import_conceptgraphs``, ``Map.from_objects`` for any objects fused
elsewhere); real models behind extras (``opg.perception``: SAM masks, CLIP crop and text
features, sentence encoders; torch is imported only when a model is made).
Hooks (room labeler, caption hook, text encoder) are Python callables. Units and frames:
metres; camera optical frame x right, y down, z forward; world frame z up.

Errors derive from ``OpgError`` (``FileFormatError``, ``ConfigError``, ``InputError``,
``HookError``); a failed read or write raises Python's ``OSError``.
"""

from ._opg import (
    ConfigError,
    FileFormatError,
    Graph,
    HookError,
    InputError,
    Map,
    Mapper,
    Navigator,
    OpgError,
    Recording,
    Segment,
    __version__,
    backproject,
    backproject_labels,
    build,
    load_graph,
    load_map,
    phrase_embedding,
    read_recording,
    segment_depth,
    transform_points,
)
from . import datasets, perception
from .conceptgraphs import import_conceptgraphs
from .pipeline import map_rgbd

__all__ = [
    "ConfigError",
    "FileFormatError",
    "Graph",
    "HookError",
    "InputError",
    "Map",
    "Mapper",
    "Navigator",
    "OpgError",
    "Recording",
    "Segment",
    "__version__",
    "backproject",
    "backproject_labels",
    "build",
    "datasets",
    "import_conceptgraphs",
    "load_graph",
    "load_map",
    "map_rgbd",
    "perception",
    "phrase_embedding",
    "read_recording",
    "segment_depth",
    "transform_points",
]
