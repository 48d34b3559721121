"""The report: the table (one row per pick), each trial's failure by cause, the pictures (the camera view with
the perceived bags, seals and grasp point; the cell after the last pick) and the animated GIF of one whole scene.

Owns how results look; pure numpy/OpenCV plus Pillow for the GIF (Pillow comes with torchvision and writes
an optimised palette GIF in one call, which OpenCV cannot). Must not run the physics or the perception.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..io import atomic_write_bytes
from ..sheet import contact_sheet
from . import confidence as C
from . import grasp_point as G
from . import pinch as P
from . import trial as T

BAG_COLOUR = np.array([30, 200, 60], np.float32)
SEAL_COLOUR = np.array([230, 30, 30], np.float32)


def view_picture(frame) -> np.ndarray:
    """The camera view with the perceived target objects (green), their part (red) and the grasp point
    (yellow cross, a line along the closing direction)."""
    image = frame.view_rgb.astype(np.float32)
    labels = frame.labels
    bag = labels.semantic == frame.class_id
    seal = bag & (labels.part == frame.part_id)
    image[bag] = 0.55 * image[bag] + 0.45 * BAG_COLOUR
    image[seal] = 0.35 * image[seal] + 0.65 * SEAL_COLOUR
    out = np.clip(image, 0, 255).astype(np.uint8)
    if frame.grasp_px is not None:
        p = tuple(int(round(v)) for v in frame.grasp_px)
        q = np.asarray(frame.closing_px) - np.asarray(frame.grasp_px)
        a = tuple(int(round(v)) for v in frame.grasp_px - q)
        b = tuple(int(round(v)) for v in frame.grasp_px + q)
        cv2.line(out, a, b, (255, 230, 0), 2, cv2.LINE_AA)
        cv2.drawMarker(out, p, (255, 255, 0), cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
    return out


def scene_picture(frames: list, picks: list[dict], after: np.ndarray, title: str, tile: int = 240) -> np.ndarray:
    """One tile per pick (the view of its last trial with its grasp point) and the cell after the last pick."""
    tiles, k = [], 0
    for p in picks:
        k += p["trials"]
        frame = frames[k - 1]
        ok = "held" if p["success"] else "not held"
        tiles.append((f"{title} pick {p['pick']}: trial {p['trials']} {ok}", view_picture(frame)))
    tiles.append(("the cell after the last pick", after))
    return contact_sheet(tiles, columns=min(4, len(tiles)), tile=tile)


def pose_sheet(pictures: list[np.ndarray], columns: int = 3, width: int = 480) -> np.ndarray:
    """The poses' pictures (each already titled: camera view | after the lift), scaled to ``width`` and laid
    out ``columns`` to a row."""
    scaled = [cv2.resize(p, (width, round(p.shape[0] * width / p.shape[1])), interpolation=cv2.INTER_AREA)
              for p in pictures]
    h = max(p.shape[0] for p in scaled)
    rows = -(-len(scaled) // columns)
    sheet = np.full((rows * h, columns * width, 3), 16, np.uint8)
    for i, p in enumerate(scaled):
        r, c = divmod(i, columns)
        sheet[r * h: r * h + p.shape[0], c * width: (c + 1) * width] = p
    return sheet


def write_gif(path: Path, frames: list[np.ndarray], fps: float, colors: int = 96) -> None:
    """An animated GIF (looping), written atomically."""
    import io

    from PIL import Image

    if not frames:
        return
    # One palette for all frames, no dithering: the wood's fine grain dithered per frame would double the size.
    palette = Image.fromarray(np.concatenate(frames[:: max(1, len(frames) // 8)], axis=0)).quantize(
        colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0, optimize=True)
    atomic_write_bytes(path, buffer.getvalue())


HELD, NO_BAG, NO_SEAL, WRONG_END, OUT_OF_VIEW = "held", "no bag", "no seal", "seal at the wrong end", "lug out of view"
ON_OTHER, COLLISION, MISSED = "pad on another object", "collision in the descent", "missed the lug"
SLIPPED, NOT_BY_LUG, IK, OTHER = "slipped in the lift", "held, not by the lug", "IK", "other"
FAILURE_CLASSES = (HELD, NO_BAG, NO_SEAL, WRONG_END, OUT_OF_VIEW, ON_OTHER, COLLISION, MISSED, SLIPPED, NOT_BY_LUG,
                   IK, OTHER)
_BY_OUTCOME = {"held": HELD, G.NO_BAG: NO_BAG, C.LONGER: NO_BAG, C.WIDER: NO_BAG, G.NO_SEAL: NO_SEAL,
               C.FAINT: NO_SEAL, G.SEAL_NOT_AT_END: WRONG_END, T.LUG_AT_BORDER: OUT_OF_VIEW,
               P.NOTHING_CAUGHT: MISSED, P.NARROW: MISSED, T.DROPPED: SLIPPED, T.NOT_BY_LUG: NOT_BY_LUG,
               T.UNREACHABLE: IK}


def failure_class(trial: dict) -> str:
    """A trial's outcome by cause (one of :data:`FAILURE_CLASSES`).

    Held at its lug: held. A pinch whose grasp point lay nearer a bag's seal than any bag's lug
    (``seal_error_mm < grasp_error_mm``): the seal at the wrong end, whatever happened next; so is "seal not at an
    end". A pad that came down above the lug: on another object where a pad touched an object other than the
    target, else a collision in the descent. Otherwise by the outcome: no bag (none seen, or every mask longer or
    wider than any bag design), no seal (none seen, or too faint), lug out of view (at the image border), missed
    the lug (closed on nothing, or narrower than the lug: not by its ends, so not lifted), slipped in the lift (not
    held after it), held but not by the lug, IK (the grasp point out of reach); anything else: other.
    """
    outcome = trial.get("outcome")
    if outcome == "held":
        return HELD
    if trial.get("seal_error_mm") is not None and trial["seal_error_mm"] < trial.get("grasp_error_mm", np.inf):
        return WRONG_END
    if outcome == P.LANDED_HIGH:
        touched = (trial.get("descent") or {}).get("pads_touch") or []
        others = [t for t in touched if t and t.startswith("object ") and t != f"object {trial.get('target')}"]
        return ON_OTHER if others else COLLISION
    return _BY_OUTCOME.get(outcome, OTHER)


def _fmt(v, spec: str, none: str = "-") -> str:
    return none if v is None else format(v, spec)


def _picks(scenes: list[dict]) -> list[tuple[dict, dict]]:
    return [(sc, p) for sc in scenes for p in sc["picks"]]


def summary(scenes: list[dict], max_trials: int = 3) -> dict:
    """Per run: bags, bags picked (within the trials), picked on a pick's first trial, picks, median grasp
    error (on the table plane, and in 3-D to the lug's centre) and seal IoU of the picks, disturbed objects,
    mean time per trial."""
    picks = [p for _, p in _picks(scenes)]
    errors = [p["grasp_error_mm"] for p in picks if p["grasp_error_mm"] is not None]
    heights = [p["height_error_mm"] for p in picks if p.get("height_error_mm") is not None]
    errors_3d = [p["grasp_error_3d_mm"] for p in picks if p.get("grasp_error_3d_mm") is not None]
    ious = [p["seal_iou"] for p in picks if p["seal_iou"] is not None]
    bags = sum(len(sc["bags"]) for sc in scenes)
    ok = [p for p in picks if p["success"] and p["trials"] <= max_trials]
    return {
        "scenes": len(scenes),
        "bags": bags,
        "picked": len({(sc["index"], p["picked"]) for sc, p in _picks(scenes) if p["success"]}),
        "first_trial": sum(p["trials"] == 1 for p in ok),
        "picks": len(picks),
        "trials": sum(p["trials"] for p in picks),
        "disturbed": sum(p.get("disturbed", 0) for p in picks),
        "median_grasp_error_mm": float(np.median(errors)) if errors else None,
        "median_height_error_mm": float(np.median(heights)) if heights else None,
        "median_grasp_error_3d_mm": float(np.median(errors_3d)) if errors_3d else None,
        "median_seal_iou": float(np.median(ious)) if ious else None,
        "mean_time_per_trial_s": float(np.mean([p["time_per_trial_s"] for p in picks])) if picks else None,
        **choices(picks),
    }


def choices(picks: list[dict]) -> dict:
    """Each trial's outcome counted by reason (all trials, and the picks' first trials), how the pinches were
    chosen (straight, turned, further in, none fits: the least blocked) and the pushes made."""
    trials = [t for p in picks for t in p["trial_log"]]
    first = [p["trial_log"][0] for p in picks if p["trial_log"]]
    kinds: dict[str, int] = {}
    for t in trials:
        f = t.get("fit")
        if f is None:
            continue
        kind = ("none fits" if not f["fits"] else "turned" if abs(f.get("turn_deg", 0.0)) > 0.1
                else "further in" if f.get("inset_mm", 0.0) > 0.1 else "straight")
        kinds[kind] = kinds.get(kind, 0) + 1
    return {"outcomes": _count(t["outcome"] for t in trials),
            "first_trial_outcomes": _count(t["outcome"] for t in first),
            "failure_classes": {k: sum(failure_class(t) == k for t in trials) for k in FAILURE_CLASSES},
            "first_trial_failure_classes": {k: sum(failure_class(t) == k for t in first) for k in FAILURE_CLASSES},
            "second_looks": sum("second_look" in t for t in trials),
            "second_looks_kept": sum(t.get("second_look", {}).get("kept") == "second" for t in trials),
            "pinch_choice": dict(sorted(kinds.items())),
            "pushes": sum(len(t.get("pushes", [])) for t in trials),
            "contact_stops": sum(bool(t.get("descent", {}).get("contact")) for t in trials),
            "re_descents": sum(len(t.get("blocked_descents", [])) for t in trials)}


def _count(values) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def cause_table(sums: dict[str, dict]) -> list[str]:
    """Trials by cause (:func:`failure_class`) per run, every class (all trials; in brackets the first trials)."""
    lines = [f"{'by cause':<28} " + " ".join(f"{n:>16}" for n in sums)]
    for k in FAILURE_CLASSES:
        lines.append(f"{k:<28} " + " ".join(
            f"{s['failure_classes'].get(k, 0):>9} ({s['first_trial_failure_classes'].get(k, 0):>3} 1st)"
            for s in sums.values()))
    return lines


def outcome_table(runs: dict[str, list[dict]]) -> str:
    """Trials by outcome per run (all trials; in brackets the picks' first trials), by cause, then the pinch
    choices and the second looks."""
    sums = {name: summary(scenes) for name, scenes in runs.items()}
    reasons = sorted({r for s in sums.values() for r in s["outcomes"]},
                     key=lambda r: -sum(s["outcomes"].get(r, 0) for s in sums.values()))
    names = list(sums)
    lines = [f"{'outcome':<28} " + " ".join(f"{n:>16}" for n in names)]
    for r in reasons:
        lines.append(f"{r:<28} " + " ".join(
            f"{sums[n]['outcomes'].get(r, 0):>9} ({sums[n]['first_trial_outcomes'].get(r, 0):>3} 1st)" for n in names))
    lines += [""] + cause_table(sums)
    for n in names:
        s = sums[n]
        lines.append(f"{n}: pinches {s['pinch_choice']}, {s['pushes']} pushes, {s['contact_stops']} descents "
                     f"stopped on contact ({s.get('re_descents', 0)} re-planned after a stop above the lug), "
                     f"{s['second_looks']} second looks ({s['second_looks_kept']} kept)")
    return "\n".join(lines)


def format_table(runs: dict[str, list[dict]], max_trials: int) -> str:
    """One row per pick of every run (``runs`` maps a run's name to its scene records), then each run's
    totals."""
    head = (f"{'run':<13} {'scn':>3} {'pk':>2} {'objs':>4} {'bag':>3} {'model':<6} {'ok':>3} {'tr':>2} "
            f"{'err mm':>6} {'dz mm':>6} {'sealIoU':>7} {'dist':>4} {'s/tr':>5}")
    lines = [head, "-" * len(head)]
    for name, scenes in runs.items():
        for sc, p in _picks(scenes):
            last = p["trial_log"][-1] if p["trial_log"] else {}
            target = p["picked"] if p["picked"] is not None else last.get("target")
            model = p.get("picked_model") or last.get("target_model") or "-"
            lines.append(
                f"{name:<13} {sc['index']:>3} {p['pick']:>2} {len(sc['scene']['objects']):>4} "
                f"{_fmt(target, 'd'):>3} {model.replace('transfusion_bag', 'A').replace('A_b', 'B'):<6} "
                f"{'yes' if p['success'] else 'NO':>3} {p['trials']:>2} {_fmt(p['grasp_error_mm'], '6.1f'):>6} "
                f"{_fmt(p.get('height_error_mm'), '6.1f'):>6} {_fmt(p['seal_iou'], '7.3f'):>7} "
                f"{p.get('disturbed', 0):>4} {p['time_per_trial_s']:>5.1f}")
    lines.append("-" * len(head))
    for name, scenes in runs.items():
        s = summary(scenes, max_trials)
        lines.append(f"{name}: {s['picked']}/{s['bags']} bags picked within {max_trials} trials, "
                     f"{s['first_trial']} on the first trial ({s['picks']} picks, {s['trials']} trials, "
                     f"{s['disturbed']} other objects disturbed); median grasp error "
                     f"{_fmt(s['median_grasp_error_mm'], '.1f')} mm "
                     f"(3-D {_fmt(s.get('median_grasp_error_3d_mm'), '.1f')} mm, "
                     f"height {_fmt(s['median_height_error_mm'], '.1f')} mm), "
                     f"median seal IoU {_fmt(s['median_seal_iou'], '.3f')}, "
                     f"{_fmt(s['mean_time_per_trial_s'], '.1f')} s per trial")
    lines += ["", outcome_table(runs)]
    return "\n".join(lines)
