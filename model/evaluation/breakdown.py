"""Error breakdown: the fate of every ground-truth thing instance and of every false positive, and the PartPQ
points each kind of error costs.

An evaluator (:class:`model.evaluation.evaluator.DatasetEvaluator`): ``reset`` / ``process(prediction,
ground_truth, objects=None, image="")`` / ``summarize``, on :class:`monitorgen.labels.LabelMap` pairs, pure numpy.
``objects`` are the test set's object records of the image (``instance``, ``occluded_share``, ``unseen``,
``touches_border``; ``monitorgen testsets`` writes them): they give each instance its overlap share, design
(seen or unseen) and whether the frame cuts it. It scores with :class:`model.evaluation.partpq.PartPQ` beside
(same rules: segments, void, crowd, the IoU > 0.5 match), so its matches are PartPQ's true positives, its
unmatched instances PartPQ's false negatives and its false positives PartPQ's.

Segments and overlaps (per image)
    g: a ground-truth thing segment that PartPQ scores (no crowd: instance 0, or a part-less segment of a class
    with parts); p: a predicted thing segment (semantic id a thing class, instance > 0), of any class.
    IoU(p, g) = |p ∩ g| / (|p ∪ g| - |p ∩ V|) as PartPQ (V: ground-truth void); cover(g, p) = |p ∩ g| / |g|.
Fate of g (the first that holds)
    * ``matched``: IoU(p, g) > ``match_iou`` with a p of its class (a PartPQ TP), its parts right;
    * ``wrong_parts``: matched, of a class with parts, and the part mean IoU inside the pair below ``part_iou``:
      over the pixels of p ∪ g (void, the class's crowd and g's pixels without a part label left out), the mean
      over the part ids present in either (label 0 and the unknown part 255 not counted) of
      |{y_g = l} ∩ {y_p = l}| / |{y_g = l} ∪ {y_p = l}|, y_g = g's part ids on g, y_p = p's on p;
    * ``missed``: the predicted things together cover less than ``little`` of g;
    * ``wrong_class``: IoU(p, g) > ``match_iou`` with a p of another class;
    * ``merged``: the p of largest overlap covers at least ``merge_cover`` of g and of another g';
    * ``split``: at least two p cover ``piece`` or more of g each, together at least ``merge_cover``;
    * ``poor_mask``: the rest (overlapped, but no p of its class has IoU > ``match_iou``).
    Each instance also keeps the largest cover(g, p) of one p, that p's class and whether it is some
    instance's match: a ``merged`` g whose p is matched was annexed by a neighbour's mask; a ``poor_mask`` g
    covered less than half by any one p was found in part only, one covered more was outlined too large.
False positives
    A p of class c that matches no g of c and lies at most ``void_fraction`` in void or c's crowd (PartPQ's FP),
    by what most of its pixels lie on in the ground truth: a stuff class (``table``), an object of its own
    class (``own_class_object``), of another class (``other_class_object``), or void.
PartPQ points lost (per class c, the counts summed over the images)
    With N_c = TP + FP/2 + FN/2, 100 - PartPQ_c = 100 * (sum_TP (1 - IoU_p) + FP/2 + FN/2) / N_c exactly, so each
    TP costs 100 (1 - IoU_p) / N_c (``matched`` or ``wrong_parts`` by its fate), each FN 50 / N_c (its fate) and
    each FP 50 / N_c (``fp_<what it lies on>``); a stuff class's loss is one component, ``stuff``.
Overlap share bins: the record's ``occluded_share`` (1 - visible / unoccluded footprint) in ``OCCLUSION_BINS``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

from monitorgen.labels import LabelMap
from monitorgen.taxonomy import VOID, Taxonomy

from .evaluator import DatasetEvaluator
from .partpq import PartPQ

FATES = ("matched", "wrong_parts", "missed", "wrong_class", "merged", "split", "poor_mask")
MISSED_FATES = FATES[2:]
LIES_ON = ("own_class_object", "other_class_object", "void")  # besides the stuff classes' names
OCCLUSION_BINS = (0.05, 0.25, 0.5, 0.75)
OCCLUSION_LABELS = ("0-5%", "5-25%", "25-50%", "50-75%", "75-100%")
UNKNOWN = "unknown"
STUFF = "stuff"


@dataclass(frozen=True)
class BreakdownConfig:
    """Thresholds of the fates (module docstring); the matching ones are PartPQ's."""

    match_iou: float = 0.5
    little: float = 0.1
    merge_cover: float = 0.5
    piece: float = 0.2
    part_iou: float = 0.5
    void_fraction: float = 0.5
    unknown_part: int = 255

    def __post_init__(self) -> None:
        for name in ("match_iou", "little", "merge_cover", "piece", "part_iou", "void_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be within 0..1, not {getattr(self, name)}")


@dataclass
class InstanceFate:
    """One ground-truth instance: its fate, best IoU with a prediction of its class and the record's measures."""

    image: str
    instance: int
    cls: str
    fate: str
    iou: float
    part_iou: float | None = None  # part mean IoU inside the matched pair (classes with parts)
    credited: float | None = None  # PartPQ's credited IoU of the match
    occluded_share: float | None = None
    unseen: bool | None = None
    cut: bool | None = None
    area: int = 0
    cover: float = 0.0  # the largest share of it one prediction covers
    dominant: str | None = None  # that prediction's class
    dominant_matched: bool | None = None  # that prediction is some instance's match (its own or another's)

    @property
    def occlusion(self) -> str:
        return UNKNOWN if self.occluded_share is None else occlusion_bin(self.occluded_share)

    @property
    def design(self) -> str:
        return UNKNOWN if self.unseen is None else "unseen" if self.unseen else "seen"

    @property
    def frame(self) -> str:
        return UNKNOWN if self.cut is None else "cut" if self.cut else "whole"


@dataclass
class FalsePositive:
    image: str
    cls: str
    lies_on: str
    area: int


def occlusion_bin(share: float) -> str:
    """The label of the overlap-share bin holding ``share`` (bins closed on the right)."""
    return OCCLUSION_LABELS[int(np.searchsorted(OCCLUSION_BINS, share, side="left"))]


@dataclass
class _Image:
    """One image's arrays and segments: g_* ground truth, p_* prediction (index maps, -1 outside)."""

    gs: np.ndarray
    gp: np.ndarray
    ps: np.ndarray
    pp: np.ndarray
    void: np.ndarray
    crowd: np.ndarray  # class id of crowd pixels, 0 elsewhere
    g_idx: np.ndarray
    g_cls: list[int] = field(default_factory=list)
    g_ids: list[int] = field(default_factory=list)
    p_idx: np.ndarray | None = None
    p_cls: list[int] = field(default_factory=list)


class ErrorBreakdown(DatasetEvaluator):
    """Fates of ground-truth instances and false positives, with PartPQ beside; see the module docstring."""

    def __init__(self, taxonomy: Taxonomy, config: BreakdownConfig = BreakdownConfig()) -> None:
        self.taxonomy = taxonomy
        self.config = config
        self.metric = PartPQ(taxonomy, match_iou=config.match_iou, void_fraction=config.void_fraction,
                             unknown_part=config.unknown_part)
        self.class_ids = self.metric.class_ids
        self.reset()

    def reset(self) -> None:
        self.metric.reset()
        self.instances: list[InstanceFate] = []
        self.false_positives: list[FalsePositive] = []
        self.crowd_segments = 0
        self.images = 0

    # --- one image ----------------------------------------------------------------------------------------

    def process(self, prediction: LabelMap, ground_truth: LabelMap, objects: list[dict] | None = None,
                image: str = "") -> None:
        """Add one image: its instances' fates, its false positives and its PartPQ counts."""
        self.metric.process(prediction, ground_truth)  # refuses a size mismatch
        im = self._segments(prediction, ground_truth)
        records = {int(o["instance"]): o for o in objects or () if "instance" in o}
        ng, np_ = len(im.g_ids), len(im.p_cls)
        both = (im.g_idx >= 0) & (im.p_idx >= 0)
        inter = np.bincount(im.g_idx[both] * np_ + im.p_idx[both], minlength=ng * np_).reshape(ng, np_)
        g_area = np.bincount(im.g_idx[im.g_idx >= 0], minlength=ng)
        p_in = im.p_idx >= 0
        p_area = np.bincount(im.p_idx[p_in], minlength=np_)
        p_void = np.bincount(im.p_idx[p_in & im.void], minlength=np_)
        union = g_area[:, None] + p_area[None, :] - inter - p_void[None, :]
        iou = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
        same = np.asarray(im.g_cls)[:, None] == np.asarray(im.p_cls, np.int64)[None, :]
        own = np.where(same, iou, 0.0)
        match = {k: int(np.argmax(own[k])) for k in range(ng) if own[k].max(initial=0.0) > self.config.match_iou}
        matched_pred = set(match.values())
        for k in range(ng):
            fate = self._instance(im, k, inter, g_area, iou, same, match)
            fate.image = image
            self._add_record(fate, records.get(im.g_ids[k]))
            self.instances.append(fate)
        for j in range(np_):
            if j not in matched_pred:
                self._false_positive(im, j, inter, p_area, image)
        self.images += 1

    def _segments(self, prediction: LabelMap, ground_truth: LabelMap) -> _Image:
        ps, pi, pp = (np.asarray(a).astype(np.int64) for a in (prediction.semantic, prediction.instance, prediction.part))
        gs, gi, gp = (np.asarray(a).astype(np.int64) for a in (ground_truth.semantic, ground_truth.instance, ground_truth.part))
        things = np.asarray(self.taxonomy.thing_ids)
        g_thing = np.isin(gs, things)
        im = _Image(gs, gp, ps, pp, ~np.isin(gs, self.class_ids), np.where(g_thing & (gi == 0), gs, 0),
                    np.full(gs.shape, -1, np.int64))
        for key in np.unique((gs * 256 + gi)[g_thing & (gi > 0)]).tolist():
            c, i = divmod(int(key), 256)
            seg = (gs == c) & (gi == i)
            if self._has_parts(c) and not np.any(gp[seg] != 0):  # PartPQ's crowd: cannot be scored on parts
                im.crowd[seg] = c
                self.crowd_segments += 1
                continue
            im.g_idx[seg] = len(im.g_ids)
            im.g_ids.append(i)
            im.g_cls.append(c)
        im.p_idx = np.full(gs.shape, -1, np.int64)
        p_thing = np.isin(ps, things) & (pi > 0)
        for key in np.unique((ps * 256 + pi)[p_thing]).tolist():
            c, i = divmod(int(key), 256)
            im.p_idx[(ps == c) & (pi == i)] = len(im.p_cls)
            im.p_cls.append(c)
        return im

    def _has_parts(self, c: int) -> bool:
        return len(self.taxonomy.parts_of.get(c, ())) > 1

    def _instance(self, im: _Image, k: int, inter, g_area, iou, same, match: dict[int, int]) -> InstanceFate:
        """The fate of ground-truth segment ``k`` (module docstring); ``match``: segment -> its matched prediction."""
        cfg, c = self.config, im.g_cls[k]
        name = self.taxonomy.semantic_classes[c]
        out = InstanceFate("", im.g_ids[k], name, "", float(np.where(same[k], iou[k], 0.0).max(initial=0.0)),
                           area=int(g_area[k]))
        cover = inter[k] / max(int(g_area[k]), 1)
        if cover.size and cover.max() > 0:
            dominant = int(np.argmax(cover))
            out.cover = float(cover[dominant])
            out.dominant = self.taxonomy.semantic_classes[im.p_cls[dominant]]
            out.dominant_matched = dominant in match.values()
        if k in match:
            j = match[k]
            best = out.iou
            g_seg, p_seg = im.g_idx == k, im.p_idx == j
            out.fate = "matched"
            out.credited = best
            if self._has_parts(c):
                ignored = im.void | (im.crowd == c)
                pp, gp = self.metric.own_parts(c, im.pp, im.gp)  # a foreign part is the unknown part
                out.credited = self.metric._part_iou(g_seg, p_seg, gp, pp, ignored)
                out.part_iou = self._inside_part_iou(g_seg, p_seg, gp, pp, ignored)
                if out.part_iou is not None and out.part_iou < cfg.part_iou:
                    out.fate = "wrong_parts"
            return out
        if cover.sum() < cfg.little:
            out.fate = "missed"
        elif np.any(~same[k] & (iou[k] > cfg.match_iou)):
            out.fate = "wrong_class"
        elif self._merged(k, inter, g_area):
            out.fate = "merged"
        elif np.count_nonzero(cover >= cfg.piece) >= 2 and cover[cover >= cfg.piece].sum() >= cfg.merge_cover:
            out.fate = "split"
        else:
            out.fate = "poor_mask"
        return out

    def _merged(self, k: int, inter, g_area) -> bool:
        if inter.shape[1] == 0:
            return False
        j = int(np.argmax(inter[k]))
        covers = inter[:, j] / np.maximum(g_area, 1)
        others = np.delete(covers, k)
        return bool(covers[k] >= self.config.merge_cover and np.any(others >= self.config.merge_cover))

    def _inside_part_iou(self, g_seg, p_seg, gp, pp, ignored) -> float | None:
        """Part mean IoU inside a matched pair, parts only (module docstring); None: no part on either."""
        evaluated = (g_seg | p_seg) & ~ignored & ~(g_seg & (gp == 0))
        y_g = np.where(g_seg, gp, 0)[evaluated]
        y_p = np.where(p_seg, pp, 0)[evaluated]
        values = []
        for label in np.union1d(np.unique(y_g), np.unique(y_p)).tolist():
            if label in (0, self.config.unknown_part):
                continue
            a, b = y_g == label, y_p == label
            values.append(np.count_nonzero(a & b) / np.count_nonzero(a | b))
        return float(np.mean(values)) if values else None

    @staticmethod
    def _add_record(fate: InstanceFate, record: dict | None) -> None:
        if record is None:
            return
        share = record.get("occluded_share")
        fate.occluded_share = None if share is None else float(share)
        fate.unseen = None if "unseen" not in record else bool(record["unseen"])
        fate.cut = None if "touches_border" not in record else bool(record["touches_border"])

    def _false_positive(self, im: _Image, j: int, inter, p_area, image: str) -> None:
        """Count an unmatched prediction as PartPQ does, and what it lies on."""
        seg = im.p_idx == j
        c = im.p_cls[j]
        area = max(int(p_area[j]), 1)
        n_void = int(np.count_nonzero(seg & im.void))
        if (n_void + int(np.count_nonzero(seg & (im.crowd == c)))) / area > self.config.void_fraction:
            return
        on = {self.taxonomy.semantic_classes[s]: int(np.count_nonzero(seg & (im.gs == s)))
              for s in self.taxonomy.stuff_ids}
        g_cls = np.asarray(im.g_cls, np.int64)
        on["own_class_object"] = int(inter[g_cls == c, j].sum()) if len(g_cls) else 0
        on["other_class_object"] = (int(inter[g_cls != c, j].sum()) if len(g_cls) else 0) + int(
            np.count_nonzero(seg & (im.crowd > 0) & (im.crowd != c)))
        on["void"] = n_void
        lies_on = max(on, key=lambda key: on[key])
        self.false_positives.append(FalsePositive(image, self.taxonomy.semantic_classes[c], lies_on, int(p_area[j])))

    # --- results --------------------------------------------------------------------------------------------

    def summarize(self) -> dict:
        """Per class: instances, fates, false positives by what they lie on, PartPQ and its points lost by
        component; the fates by overlap share, design and frame (all classes, and per class); the instances."""
        tax = self.taxonomy
        scores = self.metric.summarize()["PartPQ"]
        things = [tax.semantic_classes[c] for c in tax.thing_ids]
        classes: dict[str, dict] = {}
        for c in self.class_ids:
            name = tax.semantic_classes[c]
            mine = [f for f in self.instances if f.cls == name]
            fps = Counter(fp.lies_on for fp in self.false_positives if fp.cls == name)
            detail = {"merged_into_a_match": sum(f.fate == "merged" and bool(f.dominant_matched) for f in mine),
                      "poor_mask_under_half_covered": sum(f.fate == "poor_mask" and f.cover < 0.5 for f in mine)}
            classes[name] = {"instances": len(mine), "fates": _fate_counts(mine), "detail": detail,
                             "false_positives": dict(fps), "PartPQ": scores[name], "lost": self._lost(c, mine, fps)}
        axes = {"occlusion": lambda f: f.occlusion, "design": lambda f: f.design, "frame": lambda f: f.frame}
        by = {axis: _cross(self.instances, key) for axis, key in axes.items()}
        by_class = {axis: {name: _cross([f for f in self.instances if f.cls == name], key) for name in things}
                    for axis, key in axes.items()}
        return {"images": self.images, "config": asdict(self.config), "crowd_segments": self.crowd_segments,
                "classes": classes, "by": by, "by_class": by_class,
                "instances": [asdict(f) for f in self.instances],
                "false_positives": [asdict(fp) for fp in self.false_positives]}

    def _lost(self, c: int, mine: list[InstanceFate], fps: Counter) -> dict[str, float]:
        """PartPQ points of class ``c`` lost to each component (module docstring); they sum to 100 - PartPQ_c."""
        k = self.metric.counts[c]
        n = k.tp + 0.5 * k.fp + 0.5 * k.fn
        if n == 0:
            return {}
        if c not in self.taxonomy.thing_ids:
            return {STUFF: 100.0 * (k.tp - k.part_iou_sum + 0.5 * k.fp + 0.5 * k.fn) / n}
        out = {f: 0.0 for f in FATES}
        for f in mine:
            out[f.fate] += (1.0 - f.credited) if f.credited is not None else 0.5
        out.update({f"fp_{on}": 0.5 * v for on, v in fps.items()})
        return {key: 100.0 * v / n for key, v in out.items()}


def _fate_counts(instances: list[InstanceFate]) -> dict[str, int]:
    counts = Counter(f.fate for f in instances)
    return {f: counts.get(f, 0) for f in FATES}


def _cross(instances: list[InstanceFate], key) -> dict[str, dict[str, int]]:
    """Fate counts per value of ``key`` (an instance's overlap bin, design or frame)."""
    groups: dict[str, list[InstanceFate]] = {}
    for f in instances:
        groups.setdefault(key(f), []).append(f)
    order = {label: i for i, label in enumerate((*OCCLUSION_LABELS, "seen", "unseen", "whole", "cut", UNKNOWN))}
    return {g: _fate_counts(groups[g]) for g in sorted(groups, key=lambda g: order.get(g, len(order)))}
