"""The four test sets of the paper (section 3.1) with the simulator's exact labels:
``monitorgen testsets --out DIR [--images N] [--size S] [--seed K] [--sets D1,D2,D3,D4]``.

* D1: tabletop without overlaps, D2: tabletop with overlaps, D3: objects in a cabinet drawer without
  overlaps, D4: drawer with overlaps. No monitor: real-looking surfaces (:mod:`monitorgen.scene.surfaces`),
  other lighting, objects partly out of frame, and in every image at least one object variant never seen in
  training (the object set's ``split = "test"`` models, docs/objects.md) beside the training objects.
* Rendered from the flange camera as in the capture (the same arm, IK viewpoints, renderer, ground-truth
  composition :func:`monitorgen.ground_truth.compose_ground_truth` with its film-hidden pass, and camera realism
  :func:`monitorgen.realism.apply_camera`; with ``--refraction`` the surface seen through transparent objects
  bent, :mod:`monitorgen.refraction`). Where objects overlap the front object owns its pixels, and a seal
  is labelled where it is visible (through its own bag's port film, as an annotator sees it; not through
  another object lying on it).

The package owns the per-set image loop, the placement with forced overlaps or containment in the drawer, the
per-image lights, the occlusion and out-of-frame measures, and the test-set layout, one role a module:

* :mod:`~monitorgen.testsets.config`: the sets' specs, the run's arguments and their checks, one generator per image;
* :mod:`~monitorgen.testsets.placement`: the objects' placement (pure numpy);
* :mod:`~monitorgen.testsets.lights`: the lights' draw (pure numpy);
* :mod:`~monitorgen.testsets.render`: one set's renderer (scene, GL, viewpoints, ground truth, measures);
* :mod:`~monitorgen.testsets.writer`: the files, the indexes and the set's summary;
* :mod:`~monitorgen.testsets.run`: the job (:func:`run_testsets`, resuming);
* :mod:`~monitorgen.testsets.preview`: the contact sheet (``python -m monitorgen.testsets ROOT --out FILE``).

It must not import the mask pipeline's steps or the network; it writes through the dataset format
(:mod:`monitorgen.formats.dataset`: labels, COCO panoptic, ``dataset.json`` with the taxonomy, the Panoptic
Parts toolkit's specs) and checks each set's folder with :func:`monitorgen.formats.runs.check_run_folder`.

Layout (each set is a dataset folder: any tool that reads a dataset reads a test set)::

    DIR/testsets.json                    the sets written so far (name, folder, scene, overlap, images)
    DIR/D1/dataset.json                  "format": "monitorgen-dataset", "testset": "D1", "scene": "tabletop",
                                         every image "split": "test", with its objects' occlusion measures
    DIR/D1/images/img_00000.png          the developed camera image
    DIR/D1/labels/img_00000.png          R semantic, G instance, B part (monitorgen.labels)
    DIR/D1/panoptic/img_00000.png        COCO panoptic PNG; DIR/D1/panoptic.json, panoptic_parts.json
    DIR/D1/panoptic_parts_*spec.yaml     the Panoptic Parts toolkit's dataset and eval specs of the taxonomy
    DIR/D1/records/img_00000.json        the image's record, written last: the resume marker

Determinism: image ``i`` of set ``Dk`` draws everything from ``default_rng([seed, k, i])``, so a set's bytes
depend only on the arguments, not on which other sets or images ran, and a resumed run equals an
uninterrupted one. Every file is written to a temporary name and renamed; a kill loses at most the image in
flight.
"""

from .config import (GENERATOR_VERSION, MAX_IMAGES, OCCLUDED_SHARE, SETS, TESTSETS_FORMAT, VERSION, TestSetsConfig,
                     TestSetSpec, image_id, image_rng)
from .lights import Lights, sample_lights
from .placement import TRAINING_WEIGHT, place_for_set
from .preview import write_sheet
from .render import FRAME_TRIES, SetRenderer, SurfaceViewpoints, surface_viewpoints
from .run import SetSummary, run_testsets
from .writer import complete_images, summarise, write_image_files, write_indexes, write_root_index

__all__ = [
    "FRAME_TRIES", "GENERATOR_VERSION", "MAX_IMAGES", "OCCLUDED_SHARE", "SETS", "TESTSETS_FORMAT", "TRAINING_WEIGHT",
    "VERSION", "Lights", "SetRenderer", "SetSummary", "SurfaceViewpoints", "TestSetSpec", "TestSetsConfig",
    "complete_images", "image_id", "image_rng", "place_for_set", "run_testsets", "sample_lights", "summarise",
    "surface_viewpoints", "write_image_files", "write_indexes", "write_root_index", "write_sheet",
]
