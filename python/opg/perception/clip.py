"""An image–text model (open_clip): text → features, image crops → features, in one space.

``ClipEncoder`` is the object features' model (``encode_crops``: one L2-normalised vector per
mask or box of an RGB image, for ``opg.Mapper``) and the query's text encoder (``__call__``:
``graph.query(text, encoder=clip)``), so queries and objects compare in CLIP's space. Needs the
extra ``opg[clip]`` (``pip install 'opg[clip]'``: open-clip-torch and torch), imported when an
encoder is made, never by ``import opg``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np

from ._common import TextCache, check_rgb, check_text, has_words, regions_to_boxes, require

__all__ = ["ClipEncoder"]


def _torch() -> Any:
    return require("torch", extra="clip", user="clip")


class ClipEncoder:
    """An open_clip model in evaluation mode, without gradients, on one device (CPU by default).

    Deterministic: the same inputs on the same device and torch thread count give the same
    bytes. Text vectors are cached (``cache_size`` texts, least recently used dropped first),
    because ``graph.query`` encodes every object label, caption and room label on each call.

    Example::

        clip = ClipEncoder("ViT-B-32", "laion2b_s34b_b79k")   # or a checkpoint file's path
        feats = clip.encode_crops(rgb, masks)                 # (K, 512) float32
        hits = graph.query("the mug on the desk", encoder=clip)
    """

    def __init__(
        self,
        model_name: str,
        pretrained: Union[str, Path, None] = None,
        *,
        device: str = "cpu",
        cache_dir: Union[str, Path, None] = None,
        cache_size: int = 4096,
    ) -> None:
        """Loads ``open_clip.create_model_and_transforms(model_name, pretrained=…)`` and its
        tokenizer (``open_clip.get_tokenizer(model_name)``).

        Args:
            model_name: an open_clip architecture (``open_clip.list_models()``, or one added
                with ``open_clip.add_model_config``), e.g. ``"ViT-B-32"``.
            pretrained: a checkpoint file's path, or an open_clip pretrained tag (e.g.
                ``"laion2b_s34b_b79k"``: open_clip downloads it into ``cache_dir`` unless it
                is there); None leaves the weights random.
            device: a torch device, e.g. ``"cpu"`` or ``"cuda:0"``.
            cache_dir: where open_clip keeps downloaded weights.
            cache_size: texts whose vectors are kept (0: none).

        Raises:
            MissingExtraError: open-clip-torch or torch is not installed.
            FileNotFoundError: ``pretrained`` looks like a path (has a suffix or a separator)
                and no file is there.
        """
        open_clip = require("open_clip", extra="clip", user="clip")
        if pretrained is not None:
            p = Path(pretrained)
            if (p.suffix or len(p.parts) > 1) and not p.is_file():
                raise FileNotFoundError(f"pretrained: no checkpoint file at {str(p)!r}")
        model, _, preprocess = open_clip.create_model_and_transforms(
            model_name,
            pretrained=None if pretrained is None else str(pretrained),
            device=device,
            cache_dir=None if cache_dir is None else str(cache_dir),
        )
        self._setup(model, preprocess, open_clip.get_tokenizer(model_name), device, cache_size)

    @classmethod
    def from_model(
        cls,
        model: Any,
        preprocess: Any,
        tokenizer: Any,
        *,
        device: str = "cpu",
        cache_size: int = 4096,
    ) -> ClipEncoder:
        """An encoder around an already-built open_clip model.

        Args:
            model: an open_clip model (``encode_image``, ``encode_text``); it is put in
                evaluation mode and moved to ``device``.
            preprocess: the image transform (PIL image → tensor), e.g. the third value of
                ``open_clip.create_model_and_transforms``.
            tokenizer: list of texts → token tensor, e.g. ``open_clip.get_tokenizer(name)``.
            device: a torch device.
            cache_size: texts whose vectors are kept (0: none).
        """
        self = cls.__new__(cls)
        self._setup(model, preprocess, tokenizer, device, cache_size)
        return self

    def _setup(self, model: Any, preprocess: Any, tokenizer: Any, device: str, cache_size: int) -> None:
        self._torch = _torch()
        self.device = device
        self.model = model.to(device).eval()
        self.preprocess = preprocess
        self.tokenizer = tokenizer
        self._cache = TextCache(cache_size)
        self.dim = int(self._encode_texts(["a"]).shape[1])

    #: The dimension D of every vector.
    dim: int
    #: The torch device the model runs on.
    device: str
    #: The open_clip model (in evaluation mode).
    model: Any
    #: Its image transform (PIL image → tensor).
    preprocess: Any
    #: Its tokenizer (list of texts → token tensor).
    tokenizer: Any

    def _encode_texts(self, texts: list[str]) -> np.ndarray:
        torch = self._torch
        with torch.inference_mode():
            tokens = self.tokenizer(texts).to(self.device)
            x = self.model.encode_text(tokens, normalize=True)
        return np.ascontiguousarray(x.float().cpu().numpy(), dtype=np.float32)

    def encode_text(self, text: Union[str, Sequence[str]], *, batch_size: int = 256) -> np.ndarray:
        """L2-normalised text features: ``(D,)`` float32 for one text (cached), ``(N, D)`` for
        a list (``(0, D)`` for an empty one), ``batch_size`` texts per forward pass."""
        if isinstance(text, str):
            return self._cache.get(text, lambda t: self._encode_texts([t])[0])
        if batch_size < 1:
            raise ValueError(f"batch_size: {batch_size} is not positive")
        texts = [check_text(t, f"text[{i}]") for i, t in enumerate(text)]
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        parts = [self._encode_texts(texts[i : i + batch_size]) for i in range(0, len(texts), batch_size)]
        return np.ascontiguousarray(np.concatenate(parts), dtype=np.float32)

    def __call__(self, text: str) -> Optional[np.ndarray]:
        """``encode_text(text)``, the ``(D,)`` float32 vector, so that the encoder is
        ``graph.query``'s ``encoder``; None for a text without a letter or digit (such as the
        empty label of an unlabelled object: the query then compares the object's feature)."""
        return self.encode_text(text) if has_words(check_text(text)) else None

    def encode_crops(self, rgb: np.ndarray, regions: Any, *, padding: int = 0, batch_size: int = 64) -> np.ndarray:
        """L2-normalised image features of regions of an RGB image, one per region.

        Args:
            rgb: ``(H, W, 3)`` uint8.
            regions: boolean masks ``(K, H, W)`` (each is cropped to its bounding box) or boxes
                ``(K, 4)`` ``x0, y0, x1, y1`` in pixels (half-open; fractional edges widen to
                whole pixels), inside the image.
            padding: pixels added around each crop (clipped to the image).
            batch_size: crops per forward pass.

        Returns:
            ``(K, D)`` float32 (``(0, D)`` for no regions), in the regions' order.

        Raises:
            InputError: ``rgb`` is not ``(H, W, 3)`` uint8; masks of another size, an empty
                mask, a box outside the image, or regions of another shape (named).
        """
        image = check_rgb(rgb)
        h, w = image.shape[:2]
        if padding < 0:
            raise ValueError(f"padding: {padding} is negative")
        if batch_size < 1:
            raise ValueError(f"batch_size: {batch_size} is not positive")
        boxes = regions_to_boxes(regions, h, w)
        if boxes.shape[0] == 0:
            return np.zeros((0, self.dim), np.float32)
        pil = require("PIL.Image", extra="clip", user="clip")
        torch = self._torch
        out = []
        for start in range(0, boxes.shape[0], batch_size):
            crops = []
            for x0, y0, x1, y1 in boxes[start : start + batch_size]:
                x0, y0 = max(0, x0 - padding), max(0, y0 - padding)
                x1, y1 = min(w, x1 + padding), min(h, y1 + padding)
                crops.append(self.preprocess(pil.fromarray(image[y0:y1, x0:x1])))
            with torch.inference_mode():
                x = self.model.encode_image(torch.stack(crops).to(self.device), normalize=True)
            out.append(x.float().cpu().numpy())
        return np.ascontiguousarray(np.concatenate(out), dtype=np.float32)

    def clear_cache(self) -> None:
        """Forgets the cached text vectors."""
        self._cache.clear()

    def __repr__(self) -> str:
        return f"ClipEncoder({type(self.model).__name__}, dim={self.dim}, device={self.device!r})"
