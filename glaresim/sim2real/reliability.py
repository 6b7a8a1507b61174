"""Reliability scores of the sim-to-real report: DRM against the validity and local-variance heuristics,
pooled into AUPRC / F1 of unreliable pixels (paper eq. 2), and the DRM source (loaded once, memoised)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.config import TAU_R_PAPER
from glaresim.errors import ReaderError
from glaresim.frame import Frame

__all__ = [
    "RELIABILITY_METHODS",
    "MemoReliability",
    "ReliabilityAccumulator",
    "ReliabilitySource",
    "drm_source",
    "heuristic_reliability",
    "reliability_scores",
]

RELIABILITY_METHODS = ("drm", "validity", "local_variance")
"""Reliability methods scored (JSON keys)."""


# -- reliability ------------------------------------------------------------------------------------------
def heuristic_reliability(frame: Frame) -> dict[str, np.ndarray]:
    """The heuristic reliability scores of a labelled frame, (H, W) float32 in [0, 1] each.

    'validity': 1 where the depth is valid (``not labels.hole``), else 0; 'local_variance':
    ``glaresim.drm.local_depth_variance_reliability`` of the valid depth (5x5 window).
    """
    import torch

    from glaresim.drm.evaluate import local_depth_variance_reliability

    if frame.labels is None:
        msg = "the frame has no labels; see with_reference"
        raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
    valid = ~frame.labels.hole
    depth = np.where(valid, frame.depth_m, np.float32(0.0)).astype(np.float32)
    with torch.inference_mode():
        lv = local_depth_variance_reliability(torch.from_numpy(depth)[None, None])[0, 0].numpy()
    return {"validity": valid.astype(np.float32), "local_variance": np.ascontiguousarray(lv, dtype=np.float32)}


class ReliabilityAccumulator:
    """AUPRC / F1 of reliability maps against R*, pooled over frames (positive class: UNRELIABLE).

    Args:
        methods: method names (JSON keys).
        tau: the costmap gate tau_R: a pixel is predicted unreliable when R <= tau (Table II: 0.3).
    """

    def __init__(self, methods: Sequence[str] = RELIABILITY_METHODS, tau: float = TAU_R_PAPER) -> None:
        from glaresim.drm.evaluate import PRHistogram

        self.methods = tuple(methods)
        self.tau = float(tau)
        self._hist = {m: {"valid": PRHistogram(), "all": PRHistogram()} for m in self.methods}
        self.frames = 0

    def add(self, frame: Frame, scores: Mapping[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        """Count one labelled frame; ``scores[m]`` is method m's (H, W) R in [0, 1].

        Only pixels with a reference (D* > 0) count (without one there is no target), and only those in
        ``mask`` ((H, W) bool, e.g. a surface type) when one is given.
        """
        if frame.labels is None or frame.depth_gt_m is None:
            msg = "the frame has no labels; see with_reference"
            raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
        has_ref = frame.depth_gt_m > 0
        if mask is not None:
            has_ref = has_ref & mask
        unreliable = (frame.labels.reliability_binary < 0.5)[has_ref]  # positives: 1 - R*_binary (eq. 2)
        valid = (~frame.labels.hole)[has_ref]
        for m in self.methods:
            r = np.asarray(scores[m], dtype=np.float64)
            if r.shape != frame.shape:
                msg = f"reliability {m!r} has shape {r.shape}, frame has {frame.shape}"
                raise ValueError(msg)
            r = r[has_ref]
            score = 1.0 - r  # score of "unreliable"
            gated = r <= np.float32(self.tau)
            self._hist[m]["all"].add(score, unreliable, gated)
            self._hist[m]["valid"].add(score[valid], unreliable[valid], gated[valid])
        self.frames += 1

    def result(self) -> dict[str, Any]:
        """{'auprc': {m: AP over valid pixels}, 'auprc_all': {m: AP over all}, 'f1', 'f1_all', base rates...}."""
        first = self._hist[self.methods[0]]
        return {
            "positive_class": "unreliable",
            "frames": self.frames,
            "tau": self.tau,
            "pixels_valid": first["valid"].n,
            "pixels_all": first["all"].n,
            "unreliable_rate": first["valid"].positive_rate,
            "unreliable_rate_all": first["all"].positive_rate,
            "auprc": {m: self._hist[m]["valid"].average_precision() for m in self.methods},
            "auprc_all": {m: self._hist[m]["all"].average_precision() for m in self.methods},
            "f1": {m: self._hist[m]["valid"].f1() for m in self.methods},
            "f1_all": {m: self._hist[m]["all"].f1() for m in self.methods},
        }


ReliabilitySource = Callable[..., np.ndarray]


class MemoReliability:
    """A reliability source that computes each (depth image, previous depth image) pair once.

    The costmap loops short static sequences (the same depth arrays again) and the AUPRC pass has already
    scored every frame, so DRM runs once per real frame. Keys are the arrays' identities; the arrays are
    kept alive with the results so an identity is never reused.
    """

    def __init__(self, source: ReliabilitySource) -> None:
        self.source = source
        self._cache: dict[tuple[int, int | None], tuple[np.ndarray, np.ndarray | None, np.ndarray]] = {}

    def __call__(self, frame: Frame, previous: Frame | None = None) -> np.ndarray:
        prev = None if previous is None or previous.depth_m is frame.depth_m else previous.depth_m
        key = (id(frame.depth_m), None if prev is None else id(prev))
        hit = self._cache.get(key)
        if hit is None:
            r = self.source(frame, previous=previous if prev is not None else None)
            hit = (frame.depth_m, prev, np.asarray(r, dtype=np.float32))
            self._cache[key] = hit
        return hit[2]


def reliability_scores(frame: Frame, previous: Frame | None, drm: ReliabilitySource | None) -> dict[str, np.ndarray]:
    """Each method's R of a frame: the heuristics, and DRM's when ``drm`` is given."""
    scores = heuristic_reliability(frame)
    if drm is not None:
        scores["drm"] = drm(frame, previous=previous)
    return scores


def drm_source(model_path: str | Path | None = None, backend: str = "auto",
               refine: bool | str = "scaled") -> tuple[ReliabilitySource, dict]:
    """``glaresim.drm.Reliability`` of a weight file (None = the shipped one) and what to report about it.

    ``refine``: ``Reliability``'s ``refine`` ('auto': the weight file's native refinement,
    ``glaresim.drm.refine``, only on frames of the size it was fitted at; True: always; False: never); the
    report's ``model.refinement`` holds its windows and fit (None: the network's R alone) and
    ``model.refinement_mode`` the mode; ``model.calibration`` the weight file's calibration (knots and fit,
    None: none), which ``Reliability`` applies last.

    Raises:
        ModelError: the file is missing (the shipped one too: train it first) or corrupt.
    """
    from glaresim.drm.infer import Reliability

    rel = Reliability(model_path, backend=backend, refine=refine)
    cal = rel.calibration  # R -> P(reliable), applied last ('auto')
    info = {"path": str(rel.info.path) if rel.info else None, "sha256": rel.info.sha256 if rel.info else None,
            "backend": rel.backend, "trained_on": (rel.info.info.get("train_scenes") if rel.info else None),
            "refinement": (None if rel.refinement is None else
                           {"windows_px": list(rel.refinement.windows_px), "fit": dict(rel.refinement.fit)}),
            "refinement_mode": refine,
            "calibration": None if cal is None else {
                "knots": len(cal.x), "fit": {k: v for k, v in cal.fit.items() if not k.startswith("diagram_")}}}
    return rel, info
