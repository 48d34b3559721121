"""``monitorgen grasp``: the demo's configuration, the scenes of a seed (clutter, or the single-bag quick
check), the run over all scenes with each perception and depth, resume, and the report files.

Owns :class:`GraspConfig` (the one typed config; the CLI only parses into it), the checks that run before
anything is written, the output folder's layout and the resume rule. Must not draw pictures itself
(:mod:`.report`) nor contain the trial logic (:mod:`.trial`).

Runs: the network with the sensor's depth (``network``), the network with the renderer's clean depth
(``network_clean``), the simulator's ground truth with the sensor's depth (``oracle``): ``--perception`` and
``--depth`` choose which.

Layout of OUT::

    OUT/run.json                        the arguments (a re-run must match them, then it resumes)
    OUT/<run>/scene_XX.json             one scene's picks, written atomically when the scene is done
    OUT/<run>/scene_XX.jpg              its picture (each pick's last view + grasp point | the cell after)
    OUT/grasp_demo.gif                  the first scene of the first run, whole (every pick, every trial)
    OUT/grasp_poses.jpg                 every scene's picture of the report's run on one sheet
    OUT/grasp_report.json               {"runs": {name: {"scenes", "summary"}}, "table", "checkpoint", ...}

Resume: a scene whose JSON exists is read, not re-run, so a kill loses at most the scene in flight. Scene
``i`` draws from ``default_rng([seed, i])`` (its objects and placement, :mod:`.clutter`; the single bag's pose)
and ``default_rng([seed, i, 1])`` (its looks, the camera's noise and the sensor's), the same for every run,
so a resumed run equals an uninterrupted one and every run sees the same scenes from the same first view.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import MonitorgenError
from ..gl import require_mujoco
from ..io import read_image, read_json, write_image, write_json
from ..realism import RealismConfig
from ..render import CameraRenderer
from .bag import BagPose
from .clutter import ClutterConfig, ClutterScene, object_models, sample_scene
from .motion import MotionConfig, Planner
from .perceive import OraclePerception, load_network
from .report import format_table, pose_sheet, scene_picture, summary, write_gif
from .scene import GraspSceneConfig, build_grasp_scene
from .trial import PickRunner, TrialConfig

PERCEPTIONS = ("both", "network", "oracle")
FUSIONS = ("M_B", "M_C", "M_T", "M_P")
DEFAULT_CHECKPOINT = Path("out/train/run/checkpoint_best.pt")
REPORT_FORMAT = "monitorgen-grasp-report"
REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class PoseSampling:
    """Where the bags lie: about the work area's centre, every ``edge_every``-th pose near the first view's edge."""

    centre: tuple[float, float] = (0.0, 0.05)
    half_extent: tuple[float, float] = (0.07, 0.06)
    """Half-size (x, y) of the rectangle the other poses' centres are drawn in, m."""
    edge_radius: tuple[float, float] = (0.115, 0.135)
    """Distance of a near-edge pose's centre from the view centre, m: the first view (0.42 m up, straight
    down) shows +-0.16 m, so such a 0.19 m bag reaches out of the picture."""
    edge_every: int = 3
    face_up_probability: float = 0.5


def sample_poses(seed: int, count: int, sampling: PoseSampling = PoseSampling()) -> list[BagPose]:
    """The bag poses of a seed: position, yaw, face up or down; pose ``i`` from ``default_rng([seed, i])``."""
    poses = []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        if (i + 1) % sampling.edge_every == 0:
            r, phi = rng.uniform(*sampling.edge_radius), rng.uniform(-np.pi, np.pi)
            x, y = sampling.centre[0] + r * np.cos(phi), sampling.centre[1] + r * np.sin(phi)
        else:
            x = sampling.centre[0] + rng.uniform(-1, 1) * sampling.half_extent[0]
            y = sampling.centre[1] + rng.uniform(-1, 1) * sampling.half_extent[1]
        yaw = rng.uniform(-np.pi, np.pi)
        poses.append(BagPose(float(x), float(y), float(yaw), bool(rng.uniform() < sampling.face_up_probability)))
    return poses


SCENE_KINDS = ("clutter", "single")
DEPTH_CHOICES = ("both", "sensor", "clean")


@dataclass(frozen=True)
class GraspConfig:
    """Everything ``monitorgen grasp`` needs (defaults: the demo's 15 clutter scenes of seed 0, the network and the
    oracle, both with the sensor's depth; ``depth="both"`` adds the network with the clean depth)."""

    out: Path
    checkpoint: Path = DEFAULT_CHECKPOINT
    perception: str = "both"
    """``network`` (EfficientPPS), ``oracle`` (the simulator's ground truth) or ``both``."""
    depth: str = "sensor"
    """The grasp's depth: ``sensor`` (simulated RGB-D camera), ``clean`` (the renderer's) or ``both`` (the
    network with each; the oracle with the sensor's)."""
    scene_kind: str = "clutter"
    """``clutter`` (3-6 objects, bags of both designs, overlaps) or ``single`` (one bag alone: the quick check)."""
    poses: int = 15
    """Scenes (clutter) or bag poses (single)."""
    seed: int = 0
    fusion: str = "M_P"
    realism: bool = True
    """Camera realism (exposure, white balance, blur, noise, JPEG) on the flange camera's RGB."""
    train: bool = True
    """Build the missing checkpoint with ``make train`` (False: ``--no-train``, a missing one is an error)."""
    gif: bool = True
    progress: bool = True
    scene: GraspSceneConfig = field(default_factory=GraspSceneConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    sampling: PoseSampling = field(default_factory=PoseSampling)
    clutter: ClutterConfig = field(default_factory=ClutterConfig)

    @property
    def perceptions(self) -> tuple[str, ...]:
        return ("network", "oracle") if self.perception == "both" else (self.perception,)

    @property
    def runs(self) -> tuple[tuple[str, str, str], ...]:
        """(run name, perception, depth) of every run, the report's first."""
        depths = ("sensor", "clean") if self.depth == "both" else (self.depth,)
        out = []
        for p in self.perceptions:
            for d in (depths if p == "network" else depths[:1]):
                out.append((p if d == "sensor" else f"{p}_clean", p, d))
        return tuple(out)

    @property
    def needs_network(self) -> bool:
        return "network" in self.perceptions

    def arguments(self) -> dict:
        """What a resumed run must share with the run that wrote OUT."""
        return {"seed": self.seed, "poses": self.poses, "perception": self.perception, "depth": self.depth,
                "scene": self.scene_kind,
                "checkpoint": str(self.checkpoint) if self.needs_network else None, "fusion": self.fusion,
                "realism": self.realism, "image_size": self.scene.image_size, "max_trials": self.trial.max_trials}

    def validate(self) -> None:
        if self.perception not in PERCEPTIONS:
            raise MonitorgenError(f"--perception must be one of {', '.join(PERCEPTIONS)}, got {self.perception!r}")
        if self.depth not in DEPTH_CHOICES:
            raise MonitorgenError(f"--depth must be one of {', '.join(DEPTH_CHOICES)}, got {self.depth!r}")
        if self.scene_kind not in SCENE_KINDS:
            raise MonitorgenError(f"--scene must be one of {', '.join(SCENE_KINDS)}, got {self.scene_kind!r}")
        if not 1 <= self.poses <= 1000:
            raise MonitorgenError(f"--poses must lie in 1..1000, got {self.poses}")
        if not 1 <= self.trial.max_trials <= 20:
            raise MonitorgenError(f"--trials must lie in 1..20, got {self.trial.max_trials}")
        if not 64 <= self.scene.image_size <= 1024:
            raise MonitorgenError(f"--size must lie in 64..1024, got {self.scene.image_size}")
        if self.fusion not in FUSIONS:  # model.config.FUSIONS, without importing torch
            raise MonitorgenError(f"--fusion must be one of {', '.join(FUSIONS)}, got {self.fusion!r}")


def check_out(cfg: GraspConfig) -> None:
    """Refuse an OUT that is a file, a non-empty folder of something else, or a run of other arguments."""
    out = cfg.out
    if not out.exists():
        return
    if not out.is_dir():
        raise MonitorgenError(f"--out {out}: exists and is not a directory")
    run = out / "run.json"
    if not run.is_file():
        if any(out.iterdir()):
            raise MonitorgenError(f"--out {out}: folder is not empty and holds no grasp run (no run.json)")
        return
    theirs = read_json(run).get("arguments", {})
    ours = cfg.arguments()
    if theirs != ours:
        keys = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
        raise MonitorgenError(f"--out {out}: holds a grasp run with other arguments (differs in: {', '.join(keys)}); "
                              "use another --out or the same arguments")


def ensure_checkpoint(cfg: GraspConfig) -> None:
    """A missing checkpoint: ``make train`` builds it (in a source checkout), or, with ``--no-train``, an error."""
    if not cfg.needs_network or cfg.checkpoint.is_file():
        return
    hint = "train one with `make train`, or use --perception oracle"
    if not cfg.train:
        raise MonitorgenError(f"{cfg.checkpoint}: checkpoint not found (--no-train); {hint}")
    if not (REPO_ROOT / "Makefile").is_file():
        raise MonitorgenError(f"{cfg.checkpoint}: checkpoint not found; {hint}")
    print(f"{cfg.checkpoint}: not found; running `make train` first", file=sys.stderr)
    done = subprocess.run(["make", "-C", str(REPO_ROOT), "train"], check=False)
    if done.returncode != 0 or not cfg.checkpoint.is_file():
        raise MonitorgenError(f"{cfg.checkpoint}: `make train` did not produce it; {hint}")


def scene_path(out: Path, run: str, index: int) -> Path:
    return out / run / f"scene_{index:02d}.json"


def scene_plan(cfg: GraspConfig, index: int) -> ClutterScene:
    """Scene ``index``: a clutter scene of the seed, or the single bag at its pose (on the wood table)."""
    if cfg.scene_kind == "clutter":
        bags, others = object_models(cfg.scene.target_class)
        return sample_scene(cfg.seed, index, bags, others, cfg.clutter)
    bags, _ = object_models(cfg.scene.target_class)
    pose = sample_poses(cfg.seed, index + 1, cfg.sampling)[index]
    return ClutterScene((bags[0],), (pose,), cfg.scene.surface, cfg.scene.table_texture_seed)


class _GifRecorder:
    """Renders the overview camera and the flange camera side by side every ``1 / fps`` s of simulated time
    (the GIF's frames); ``seconds`` is the wall time spent rendering them (kept out of the trial timings)."""

    def __init__(self, scene, renderer, fps: float) -> None:
        self.scene, self.renderer = scene, renderer
        self.every = max(1, int(round(1.0 / (fps * scene.model.opt.timestep))))
        self.frames: list[np.ndarray] = []
        self.seconds = 0.0
        self._n = 0

    def __call__(self, data) -> None:
        if self._n % self.every == 0:
            t0 = time.perf_counter()
            tiles = []
            for camera in (self.scene.overview_id, self.scene.camera_id):
                self.renderer.update(data, camera)
                tiles.append(self.renderer.rgb())
            self.frames.append(np.concatenate(tiles, axis=1))
            self.seconds += time.perf_counter() - t0
        self._n += 1


GIF_FPS, GIF_SIZE = 10.0, 256


def run_grasp(cfg: GraspConfig) -> dict:
    """Run (or resume) the demo described by ``cfg``; returns the report (also written to OUT)."""
    cfg.validate()
    check_out(cfg)
    ensure_checkpoint(cfg)
    perceptions = {}
    if cfg.needs_network:
        perceptions["network"] = load_network(cfg.checkpoint, cfg.fusion)
    require_mujoco()
    out = cfg.out
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "run.json", {"format": "monitorgen-grasp-run", "arguments": cfg.arguments()})
    results: dict[str, list[dict]] = {name: [] for name, _, _ in cfg.runs}
    planner = None
    t_start = time.perf_counter()
    with tqdm(total=cfg.poses * len(cfg.runs), desc=f"grasp ({cfg.scene_kind})", unit="scene", file=sys.stderr,
              disable=not cfg.progress, dynamic_ncols=True) as bar:
        for i in range(cfg.poses):
            todo = {name for name, _, _ in cfg.runs if not scene_path(out, name, i).is_file()}
            for name, _, _ in cfg.runs:
                if name not in todo:
                    results[name].append(read_json(scene_path(out, name, i)))
                    bar.update(1)
            if todo:
                planner = _run_scene(cfg, i, todo, perceptions, planner, results, bar)
    return _write_report(cfg, results, perceptions, t_start)


def _run_scene(cfg: GraspConfig, i: int, todo: set[str], perceptions: dict, planner: Planner | None,
               results: dict[str, list[dict]], bar) -> Planner:
    """Scene ``i`` compiled once and picked by every run in ``todo`` (records appended to ``results``); the
    planner (built on the first scene's model, then shared)."""
    size = cfg.scene.image_size
    plan = scene_plan(cfg, i)
    scene_cfg = replace(cfg.scene, surface=plan.surface, table_texture_seed=plan.texture_seed)
    scene = build_grasp_scene(scene_cfg, objects=plan.objects, taxonomy=None)
    if planner is None:
        planner = Planner(scene, cfg.motion)
    renderer = CameraRenderer(scene.model, size, size)
    gif_renderer = CameraRenderer(scene.model, GIF_SIZE, GIF_SIZE) if cfg.gif and i == 0 else None
    try:
        for k, (name, perception, depth) in enumerate(cfg.runs):
            if name not in todo:
                continue
            percept = perceptions.get(perception) or OraclePerception(scene.taxonomy)
            runner = PickRunner(scene, renderer, percept, RealismConfig(enabled=cfg.realism),
                                replace(cfg.trial, depth=depth), cfg.motion, planner)
            gif = _GifRecorder(scene, gif_renderer, GIF_FPS) if gif_renderer is not None and k == 0 else None
            results[name].append(_pick_scene(cfg, i, name, plan, runner, renderer, gif))
            bar.update(1)
    finally:
        renderer.close()
        if gif_renderer is not None:
            gif_renderer.close()
    return planner


def _pick_scene(cfg: GraspConfig, i: int, name: str, plan: ClutterScene, runner: PickRunner,
                renderer: CameraRenderer, gif: _GifRecorder | None) -> dict:
    """One run's picks in scene ``i``: its picture (and the GIF), then its record, written last (the scene counts
    as done only once everything is on disk); returns the record."""
    scene = runner.scene
    picks, frames = runner.run_scene(list(plan.poses), np.random.default_rng([cfg.seed, i, 1]), gif,
                                     max_picks=1 if cfg.scene_kind == "single" else None)
    renderer.update(runner.data, scene.overview_id)
    after = renderer.rgb()
    bags = [b.index for b in scene.bags]
    record = {"index": i, "scene": plan.to_json(), "bags": bags,
              "bag_models": [b.name for b in scene.bags], "picks": picks,
              "picked": sorted(p["picked"] for p in picks if p["picked"] is not None)}
    path = scene_path(cfg.out, name, i)
    write_image(path.with_suffix(".jpg"), scene_picture(frames, picks, after, f"{name} scene {i}"), jpeg_quality=85)
    if gif is not None:
        write_gif(cfg.out / "grasp_demo.gif", gif.frames, GIF_FPS)
    write_json(path, record)
    return record


def _write_report(cfg: GraspConfig, results: dict[str, list[dict]], perceptions: dict, t_start: float) -> dict:
    """The report over every run's scenes (and the report run's pose sheet), written to OUT; returned."""
    out = cfg.out
    for name in results:
        results[name].sort(key=lambda r: r["index"])
    main = cfg.runs[0][0]
    report = {
        "format": REPORT_FORMAT,
        "scene_kind": cfg.scene_kind,
        "main": main,
        "runs": {name: {"scenes": recs, "summary": summary(recs)} for name, recs in results.items()},
        "summary": summary(results[main]),
        "checkpoint": str(cfg.checkpoint) if cfg.needs_network else None,
        "fusion": cfg.fusion if cfg.needs_network else None,
        "checkpoint_info": perceptions["network"].info if cfg.needs_network else None,
        "seed": cfg.seed,
        "max_trials": cfg.trial.max_trials,
        "realism": cfg.realism,
        "seconds_this_run": time.perf_counter() - t_start,
    }
    report["table"] = format_table(results, cfg.trial.max_trials)
    pictures = [read_image(scene_path(out, main, r["index"]).with_suffix(".jpg")) for r in results[main]]
    write_image(out / "grasp_poses.jpg", pose_sheet(pictures), jpeg_quality=85)
    write_json(out / "grasp_report.json", report)
    return report
