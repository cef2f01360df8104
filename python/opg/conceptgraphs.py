"""ConceptGraphs maps into opg: :func:`import_conceptgraphs` reads a ConceptGraphs map file
(``.pkl.gz``) into an :class:`opg.Map`, so that an existing map becomes a graph
(``opg.build(opg.import_conceptgraphs(path))``).

Schemas read (ConceptGraphs, github.com/concept-graphs/concept-graphs):

- ``conceptgraph/slam/cfslam_pipeline_batch.py`` at main ``5c4da70b45f6398d68cb8bfc984502cd9ecaea93``
  (2024-06-19), ``full_pcd_*.pkl.gz``: a dict ``{"objects": [...], "bg_objects": [...] | None,
  "cfg", "class_names", "class_colors"}``; each object as ``MapObjectList.to_serializable``
  (``conceptgraph/slam/slam_classes.py``) leaves it: ``pcd_np`` ``(N, 3)`` points,
  ``bbox_np`` ``(8, 3)``, ``pcd_color_np``, ``clip_ft`` ``(D,)``, ``text_ft``, ``class_name``
  (a list, one name per detection), ``class_id`` (a list), ``num_detections``, ``n_points``, …;
  ``bg_objects`` are the wall, floor and ceiling, each fused into one object.
- ``conceptgraph/utils/general_utils.py`` ``save_pointcloud`` at ali-dev
  ``dc00a8abe965e74a19441efd03168052f81fa284`` (2024-06-10), ``pcd_*.pkl.gz``: the same dict
  without ``bg_objects``, plus ``edges``; objects carry ``class_name`` as one string,
  ``captions`` (a list, one per detection), ``is_background`` (wall, floor, ceiling objects in
  the same list), ``n_points`` as an int.
- ``conceptgraph/scenegraph/build_scenegraph_cfslam.py`` (main, as above),
  ``scene_map_cfslam_pruned.pkl.gz``: a plain list of such objects, each with a
  ``caption_dict`` ``{"id", "captions", "response": {"summary", "possible_tags",
  "object_tag"}}`` from the LLM.

What becomes of each object: points ← ``pcd_np``; feature ← ``clip_ft`` (the image feature; one
dimension for the whole map); label ← ``class_name`` (the most frequent one of a list, ties by
first appearance), else ``class_names[class_id]`` (most frequent id), else the LLM's
``caption_dict.response.object_tag``, else empty; caption ← ``caption_dict.response.summary``,
else the most frequent of ``captions``, else empty; detection count ← ``num_detections`` (else
the length of ``class_id``, else 1).

ConceptGraphs keeps no separate wall and floor points for occupancy: its background objects
(``bg_objects`` and objects with ``is_background``) are taken as the structure points, with
``structure_points`` given by the caller added. Without any (the usual ``skip_bg`` maps), the
floor is derived: a plane at the lowest object point under the objects' horizontal extent
grown by ``floor_margin_m``, so the graph has one room without walls or doorways, and its
navigation graph covers that rectangle — pass real wall and floor points
(``structure_points``) for rooms. ConceptGraphs keeps no trajectory either, and the navigation
graph's free space grows from trajectory poses: pass the camera positions (``trajectory``), or
one position is derived (the floor point farthest from objects and walls); the graph then has no
trajectory nodes beyond it, only doorway and free-space nodes.

**Unpickling is dangerous**: a pickle can run any code when loaded. This reader never imports
what a file names: its ``pickle.Unpickler.find_class`` gives numpy's array, dtype and scalar
reconstructors and a short list of inert builtins (``set``, ``frozenset``, ``complex``,
``bytearray``, ``slice``, ``range``, ``collections.OrderedDict``) their real classes, and every
other name (``omegaconf.DictConfig``, ``uuid.UUID``, torch tensors, ``os.system``) an inert
placeholder that takes any arguments and does nothing — so a file's unknown parts (a
configuration, a uuid) are skipped, a required field that was one of them is an error naming it,
and nothing the file names is ever called. Still, read only files you trust.
"""

from __future__ import annotations

import gzip
import io
import pickle
from collections import Counter
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np

from ._opg import FileFormatError, InputError, Map

__all__ = ["import_conceptgraphs", "load_conceptgraphs_pickle"]

_NUMPY = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}
_BUILTINS = {"set", "frozenset", "complex", "bytearray", "slice", "range"}


class _Opaque:
    """What a pickled name outside the allow-list becomes: takes any arguments and state, does
    nothing, remembers the name."""

    pickled_as = "?"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        pass

    def __setitem__(self, key: Any, value: Any) -> None:
        pass

    def append(self, value: Any) -> None:
        """Ignored (a pickled list subclass's items)."""

    def extend(self, values: Any) -> None:
        """Ignored."""

    def __repr__(self) -> str:
        return f"<not unpickled: {self.pickled_as}>"


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _NUMPY:
            # numpy 2 moved numpy.core to numpy._core; resolve either name to the module this
            # numpy has, without touching the deprecated alias.
            real = "numpy._core" if hasattr(np, "_core") else "numpy.core"
            mod = module.replace("numpy._core", real).replace("numpy.core", real)
            if mod == "numpy":
                return getattr(np, name)
            import importlib

            return getattr(importlib.import_module(mod), name)
        if module == "builtins" and name in _BUILTINS:
            import builtins

            return getattr(builtins, name)
        if (module, name) == ("collections", "OrderedDict"):
            from collections import OrderedDict

            return OrderedDict
        return type(f"Opaque_{name}", (_Opaque,), {"pickled_as": f"{module}.{name}"})


def load_conceptgraphs_pickle(path: Union[str, Path]) -> Any:
    """The unpickled contents of a (gzipped or plain) pickle file, read with the restricted
    unpickler (module docs): numpy arrays and plain Python data; anything else an inert
    placeholder.

    Raises:
        FileFormatError: not a pickle, or a truncated or corrupt one (naming the file).
        OSError: the file cannot be read.
    """
    p = Path(path)
    raw = p.read_bytes()
    try:
        data = gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw
    except (OSError, EOFError) as e:
        raise FileFormatError(f"{p}: not a readable gzip file ({e})") from None
    try:
        return _RestrictedUnpickler(io.BytesIO(data)).load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError,
            IndexError, KeyError, MemoryError, ImportError) as e:
        raise FileFormatError(f"{p}: not a readable pickle ({type(e).__name__}: {e})") from None


def _what(v: Any) -> str:
    if isinstance(v, _Opaque):
        return f"a pickled {v.pickled_as} (opg unpickles numpy arrays and plain data only)"
    if isinstance(v, np.ndarray):
        return f"an array of shape {v.shape} and dtype {v.dtype}"
    return f"a {type(v).__name__}"


def _array(v: Any, where: str, field: str) -> np.ndarray:
    if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
        v = np.asarray(v, dtype=np.float64)
    if not isinstance(v, np.ndarray) or v.dtype.kind not in "fiu":
        raise FileFormatError(f"{where}: field {field!r} is {_what(v)}, expected a numeric array")
    return v


def _most_common(values: list[Any]) -> Any:
    counts = Counter(values)
    best = max(counts.values())
    return next(v for v in values if counts[v] == best)


def _label(o: dict[str, Any], class_names: Any, where: str) -> str:
    name = o.get("class_name")
    if isinstance(name, str):
        return name
    if isinstance(name, (list, tuple)) and name:
        names = [n for n in name if isinstance(n, str)]
        if len(names) != len(name):
            raise FileFormatError(f"{where}: field 'class_name' holds non-strings")
        return str(_most_common(names))
    if name is not None and not isinstance(name, (list, tuple)):
        raise FileFormatError(f"{where}: field 'class_name' is {_what(name)}, expected a string")
    ids = o.get("class_id")
    if isinstance(ids, (list, tuple, np.ndarray)) and len(ids) > 0 and isinstance(
        class_names, (list, tuple)
    ):
        try:
            i = int(_most_common([int(x) for x in ids]))
        except (TypeError, ValueError):
            raise FileFormatError(f"{where}: field 'class_id' holds non-integers") from None
        if not 0 <= i < len(class_names):
            raise FileFormatError(
                f"{where}: field 'class_id' {i} is not an index of class_names "
                f"({len(class_names)} names)"
            )
        return str(class_names[i])
    tag = _response(o).get("object_tag")
    return tag if isinstance(tag, str) else ""


def _response(o: dict[str, Any]) -> dict[str, Any]:
    cd = o.get("caption_dict")
    r = cd.get("response") if isinstance(cd, dict) else None
    return r if isinstance(r, dict) else {}


def _caption(o: dict[str, Any]) -> str:
    summary = _response(o).get("summary")
    if isinstance(summary, str) and summary:
        return summary
    caps = o.get("captions")
    if isinstance(caps, (list, tuple)):
        texts = [c for c in caps if isinstance(c, str) and c]
        if texts:
            return str(_most_common(texts))
    if isinstance(caps, str):
        return caps
    return ""


def _detections(o: dict[str, Any], where: str) -> int:
    n = o.get("num_detections")
    if n is None:
        ids = o.get("class_id")
        return len(ids) if isinstance(ids, (list, tuple)) and ids else 1
    try:
        v = int(n)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}: field 'num_detections' is {_what(n)}") from None
    if v < 1:
        raise FileFormatError(f"{where}: field 'num_detections' is {v}, expected ≥ 1")
    return v


def _points(o: dict[str, Any], where: str) -> np.ndarray:
    if "pcd_np" not in o:
        keys = ", ".join(sorted(map(str, o)))[:200]
        raise FileFormatError(
            f"{where}: field 'pcd_np' (the object's points) is missing (fields: {keys})"
        )
    pts = _array(o["pcd_np"], where, "pcd_np")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise FileFormatError(f"{where}: field 'pcd_np' has shape {pts.shape}, expected (N, 3)")
    if len(pts) == 0:
        raise FileFormatError(f"{where}: field 'pcd_np' has no points")
    if not np.all(np.isfinite(pts)):
        raise FileFormatError(f"{where}: field 'pcd_np' has non-finite points")
    return np.ascontiguousarray(pts, dtype=np.float32)


def _structure(objs: Any, where: str) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    if objs is None:
        return out
    if not isinstance(objs, (list, tuple)):
        raise FileFormatError(f"{where} is {_what(objs)}, expected a list of objects")
    for i, o in enumerate(objs):
        if not isinstance(o, dict):
            raise FileFormatError(f"{where}[{i}] is {_what(o)}, expected a dict")
        out.append(_points(o, f"{where}[{i}]"))
    return out


def _derived_floor(points: list[np.ndarray], margin_m: float, step_m: float) -> np.ndarray:
    allp = np.concatenate(points)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    xs = np.arange(lo[0] - margin_m, hi[0] + margin_m + step_m / 2, step_m)
    ys = np.arange(lo[1] - margin_m, hi[1] + margin_m + step_m / 2, step_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, lo[2])], axis=1).astype(np.float32)


def _seed_position(structure: np.ndarray, objects: list[np.ndarray]) -> np.ndarray:
    """A free floor position away from objects and walls: among the structure points within
    10 cm of the lowest (floor), the one farthest (xy) from every object's box and from the
    wall points 0.2–1.8 m above the floor; deterministic (the first of equals)."""
    z0 = float(structure[:, 2].min())
    floor = structure[structure[:, 2] <= z0 + 0.1]
    floor = floor[:: max(1, len(floor) // 2000)]
    walls = structure[(structure[:, 2] >= z0 + 0.2) & (structure[:, 2] <= z0 + 1.8)]
    walls = walls[:: max(1, len(walls) // 2000)]
    xy = floor[:, :2].astype(np.float64)
    clear = np.full(len(xy), np.inf)
    for o in objects:
        lo, hi = o[:, :2].min(axis=0), o[:, :2].max(axis=0)
        d = np.maximum(np.maximum(lo - xy, xy - hi), 0.0)
        clear = np.minimum(clear, np.hypot(d[:, 0], d[:, 1]))
    if len(walls):
        w = walls[:, :2].astype(np.float64)
        for start in range(0, len(xy), 256):
            chunk = xy[start : start + 256]
            d = np.sqrt(((chunk[:, None, :] - w[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            clear[start : start + 256] = np.minimum(clear[start : start + 256], d)
    best = int(np.argmax(clear))
    return np.array([[xy[best, 0], xy[best, 1], z0]])


def import_conceptgraphs(
    path: Union[str, Path],
    *,
    structure_points: Any = None,
    trajectory: Any = None,
    derive_floor: bool = True,
    floor_margin_m: float = 1.0,
    config: Optional[dict[str, Any]] = None,
) -> Map:
    """Reads a ConceptGraphs map (``.pkl.gz``, module docs for the schemas) into an opg map.

    Args:
        path: the file (gzipped or plain pickle).
        structure_points: ``(S, 3)`` wall and floor points (m, the map's world frame) to add to
            the map's background objects, or None.
        trajectory: ``(T, 3)`` positions the robot or camera was at (m, world frame; e.g. the
            dataset's camera positions), where the navigation graph's free space grows from;
            None for one derived position — the floor point farthest from objects and walls.
        derive_floor: without any structure points, derive a floor plane under the objects
            (module docs); False leaves the map without, and ``opg.build`` then refuses it.
        floor_margin_m: how far the derived floor reaches beyond the objects (m).
        config: :class:`opg.Mapper` settings for the voxel sizes and point cap (dict).

    Returns:
        The :class:`opg.Map` (objects in file order, background objects left out), for
        :func:`opg.build`; its ``source`` is the file's name.

    Raises:
        FileFormatError: not a pickle, or not in a ConceptGraphs schema — naming the field and
            the object's index (``objects[3]: field 'pcd_np' is missing``).
        OSError: the file cannot be read.
    """
    p = Path(path)
    doc = load_conceptgraphs_pickle(p)
    class_names: Any = None
    bg: list[np.ndarray] = []
    if isinstance(doc, dict):
        if "objects" not in doc:
            keys = ", ".join(sorted(map(str, doc)))[:200]
            raise FileFormatError(f"{p}: a dict without 'objects' (keys: {keys})")
        objs = doc["objects"]
        class_names = doc.get("class_names")
        bg = _structure(doc.get("bg_objects"), f"{p}: bg_objects")
        top = "objects"
    elif isinstance(doc, (list, tuple)):
        objs, top = doc, "objects"
    else:
        raise FileFormatError(
            f"{p}: the top level is {_what(doc)}, expected a list of objects or a dict with "
            "'objects'"
        )
    if not isinstance(objs, (list, tuple)):
        raise FileFormatError(f"{p}: 'objects' is {_what(objs)}, expected a list")
    points: list[np.ndarray] = []
    features: list[np.ndarray] = []
    labels: list[str] = []
    captions: list[str] = []
    counts: list[int] = []
    dim: Optional[int] = None
    for i, o in enumerate(objs):
        where = f"{p}: {top}[{i}]"
        if not isinstance(o, dict):
            raise FileFormatError(f"{where} is {_what(o)}, expected a dict")
        if o.get("is_background") is True:
            bg.append(_points(o, where))
            continue
        pts = _points(o, where)
        if "clip_ft" not in o:
            raise FileFormatError(f"{where}: field 'clip_ft' (the object's feature) is missing")
        f = _array(o["clip_ft"], where, "clip_ft").astype(np.float32).reshape(-1)
        if f.size == 0 or (dim is not None and f.size != dim):
            raise FileFormatError(
                f"{where}: field 'clip_ft' has {f.size} values, "
                + (f"the objects before have {dim}" if dim else "expected at least one")
            )
        if not np.all(np.isfinite(f)) or not np.any(f):
            raise FileFormatError(f"{where}: field 'clip_ft' is zero or not finite")
        dim = f.size
        points.append(pts)
        features.append(f)
        labels.append(_label(o, class_names, where))
        captions.append(_caption(o))
        counts.append(_detections(o, where))
    if not points:
        raise FileFormatError(f"{p}: no (foreground) objects")
    structure = list(bg)
    if structure_points is not None:
        s = np.asarray(structure_points, dtype=np.float32)
        if s.ndim != 2 or s.shape[1] != 3:
            raise InputError(f"structure_points: shape {s.shape} is not (S, 3)")
        structure.append(s)
    if not structure and derive_floor:
        step = float((config or {}).get("structure_voxel_m", 0.05))
        structure.append(_derived_floor(points, floor_margin_m, step))
    all_structure = np.concatenate(structure) if structure else None
    if trajectory is None and all_structure is not None and len(all_structure):
        trajectory = _seed_position(all_structure, points)
    try:
        return Map.from_objects(
            points,
            np.stack(features),
            labels=labels,
            captions=captions,
            detection_counts=counts,
            structure_points=all_structure,
            trajectory=trajectory,
            source=p.name,
            config=config,
        )
    except InputError as e:
        raise FileFormatError(f"{p}: {e}") from None
