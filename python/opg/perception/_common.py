"""Helpers shared by the model wrappers: lazy imports of the extras, input checks, a text cache."""

from __future__ import annotations

import importlib
from collections import OrderedDict
from typing import Any, Callable

import numpy as np

from .._opg import InputError


class MissingExtraError(ImportError):
    """A model package behind an extra (``opg[clip]``, ``opg[sam]``, ``opg[text]``) is not
    installed; the message names the extra and the command that installs it."""


def require(module: str, *, extra: str, user: str) -> Any:
    """Imports ``module`` (a package of the extra ``extra``) for ``opg.perception.<user>``.

    Raises:
        MissingExtraError: the package is not installed (its ``__cause__`` is the original
            ``ImportError``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingExtraError(
            f"opg.perception.{user} needs the extra opg[{extra}]: pip install 'opg[{extra}]' "
            f"(importing {module!r} failed: {e})"
        ) from e


def check_rgb(rgb: Any, what: str = "rgb") -> np.ndarray:
    """``rgb`` as a C-contiguous ``(H, W, 3)`` uint8 array, or :class:`opg.InputError`."""
    if not isinstance(rgb, np.ndarray):
        raise InputError(f"{what}: expected a numpy array (H, W, 3) uint8, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise InputError(f"{what}: shape {tuple(rgb.shape)} is not (H, W, 3) with H, W > 0")
    if rgb.dtype != np.uint8:
        raise InputError(
            f"{what}: dtype {rgb.dtype} is not uint8 (8-bit RGB; e.g. (image * 255).round().astype(numpy.uint8))"
        )
    return np.ascontiguousarray(rgb)


def regions_to_boxes(regions: Any, height: int, width: int) -> np.ndarray:
    """Pixel boxes ``(K, 4)`` int64 ``x0, y0, x1, y1`` (half-open) of ``regions``: boolean masks
    ``(K, H, W)`` (each mask's bounding box) or boxes ``(K, 4)`` (``x0, y0, x1, y1`` in pixels,
    fractional ones widened to whole pixels). Raises :class:`opg.InputError` naming the region."""
    a = np.asarray(regions)
    if a.dtype == np.bool_:
        if a.ndim != 3 or a.shape[1:] != (height, width):
            raise InputError(
                f"masks: shape {tuple(a.shape)} is not (K, {height}, {width}), the image's size"
            )
        boxes = np.zeros((a.shape[0], 4), np.int64)
        for k, m in enumerate(a):
            rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
            if rows.size == 0:
                raise InputError(f"masks[{k}]: the mask is empty (no pixel set)")
            boxes[k] = (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
        return boxes
    if a.ndim != 2 or a.shape[1] != 4:
        raise InputError(
            f"regions: shape {tuple(a.shape)} with dtype {a.dtype} is neither boolean masks "
            f"(K, {height}, {width}) nor boxes (K, 4) x0, y0, x1, y1"
        )
    if a.shape[0] == 0:
        return np.zeros((0, 4), np.int64)
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise InputError(f"boxes: dtype {a.dtype} is not a real number type")
    f = a.astype(np.float64)
    for k, (x0, y0, x1, y1) in enumerate(f):
        if not np.isfinite(f[k]).all():
            raise InputError(f"boxes[{k}]: {f[k].tolist()} has a non-finite value")
        if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
            raise InputError(
                f"boxes[{k}]: {f[k].tolist()} is not a non-empty box x0, y0, x1, y1 inside the "
                f"{width} x {height} image (0 <= x0 < x1 <= {width}, 0 <= y0 < y1 <= {height})"
            )
    return np.concatenate([np.floor(f[:, :2]), np.ceil(f[:, 2:])], axis=1).astype(np.int64)


class TextCache:
    """A bounded least-recently-used cache of text → vector (``Graph.query`` encodes every
    object label, caption and room label on each call, mostly the same texts)."""

    def __init__(self, size: int) -> None:
        if size < 0:
            raise ValueError(f"cache_size: {size} is negative (0 turns the cache off)")
        self.size = size
        self._entries: OrderedDict[str, np.ndarray] = OrderedDict()

    def get(self, text: str, compute: Callable[[str], np.ndarray]) -> np.ndarray:
        """The cached vector of ``text`` (a copy), computing and storing it if absent."""
        if self.size == 0:
            return compute(text)
        v = self._entries.get(text)
        if v is None:
            v = compute(text)
            self._entries[text] = v
            if len(self._entries) > self.size:
                self._entries.popitem(last=False)
        else:
            self._entries.move_to_end(text)
        return v.copy()

    def clear(self) -> None:
        """Forgets every entry."""
        self._entries.clear()


def check_text(text: Any, what: str = "text") -> str:
    """``text`` if it is a ``str``, else ``TypeError`` naming the argument."""
    if not isinstance(text, str):
        raise TypeError(f"{what}: expected str, got {type(text).__name__}")
    return text


def has_words(text: str) -> bool:
    """Whether ``text`` has a letter or digit: an encoder used as ``graph.query``'s ``encoder``
    answers None for one that has not (an object without a label has the label ``""``, and a
    vector for it would count as a label that disagrees with every query)."""
    return any(c.isalnum() for c in text)
