"""A pick that has seen no bag yet looks again from higher up (monitorgen.grasp.trial: ``search_distance``), then
re-centres on the bag it finds there: a real pick of a bag that lies half outside the first view, with a
perception that, like the network, does not see a bag cut by the image border."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgen.realism import RealismConfig


def test_a_bag_outside_the_first_view_is_found_from_higher_up_and_picked():
    from dataclasses import replace

    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PoseRunner, TrialConfig
    from monitorgen.labels import LabelMap
    from monitorgen.render import CameraRenderer

    bags, _ = object_models("transfusion_bag")
    design_b = next(b for b in bags if b.name == "transfusion_bag_b")
    scene = build_grasp_scene(GraspSceneConfig(image_size=128), objects=(design_b,))

    class NoCutBags(OraclePerception):
        """The ground truth without the bags whose mask touches the image border."""

        def __call__(self, view):
            truth = view.ground_truth
            semantic, instance = truth.semantic.copy(), truth.instance.copy()
            for i in np.unique(instance[instance > 0]):
                m = instance == i
                if m[:2].any() or m[-2:].any() or m[:, :2].any() or m[:, -2:].any():
                    semantic[m], instance[m] = 0, 0
            return LabelMap(semantic, instance, np.where(instance > 0, truth.part, 0).astype(truth.part.dtype))

    pose = BagPose(0.155, 0.05, np.pi / 2, True)  # x from 0.11 to 0.20 m: the first view shows +-0.16 m
    records = {}
    with CameraRenderer(scene.model, 128, 128) as renderer:
        for name, cfg in (("search", TrialConfig()), ("former", replace(TrialConfig(), search_distance=0.0))):
            runner = PoseRunner(scene, renderer, NoCutBags(scene.taxonomy), RealismConfig(enabled=False), cfg)
            records[name], _ = runner.run(pose, np.random.default_rng(4))
    log = records["search"]["trial_log"]
    assert log[0]["outcome"] == "no bag seen" and log[1]["looks"] >= 2, [t["outcome"] for t in log]
    assert records["search"]["success"] and records["search"]["trials"] == 2, [(t["outcome"], t.get("looks"), t.get("grasp_error_mm")) for t in log]
    assert log[1]["grasp_error_mm"] < 8.0
    former = records["former"]["trial_log"]
    assert not records["former"]["success"] and all(t["outcome"] == "no bag seen" for t in former), \
        [t["outcome"] for t in former]
