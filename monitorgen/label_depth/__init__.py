"""Variant A of the paper's data collection (section 2.2.1): labels from an RGB-D camera's point cloud of objects
lying on a table, ``monitorgen label-depth CAPTURE --out DATASET``.

:mod:`.pointcloud` (depth image -> world points), :mod:`.steps` (the three steps as pure functions),
:mod:`.pipeline` (one pose, the whole capture into the dataset format of :mod:`monitorgen.dataset`).
Must not import the renderer, the monitor pipeline's steps or the network; reads the capture (never its ground
truth: that is :mod:`monitorgen.quality`'s). Needs the ``variant-a`` extra (scikit-learn, SciPy), which
:mod:`.steps` and :mod:`.pipeline` import at their top: the CLI imports this room for ``label-depth`` only.
"""
