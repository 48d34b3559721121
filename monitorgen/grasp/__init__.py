"""The grasp demo (EfficientPPS section 3.4, in clutter): in scenes of 3-6 objects the arm picks every
transfusion bag at its lug, opposite the seal that the part-panoptic network finds, the grasp's 3-D point from
the simulated RGB-D sensor, in a MuJoCo cell with a table, the project's arm under joint servos and a 2F-85-like
gripper.

Modules, one concern each: :mod:`.clutter` (which objects, where, on which surface), :mod:`.scene` (the cell,
the jointed bags, the other objects, ground-truth tables), :mod:`.perceive` (flange camera view, sensor depth,
network or oracle label map, targets, support plane, rays), :mod:`.grasp_point` (pure numpy geometry),
:mod:`.motion` (mink IK, trajectory, servo execution), :mod:`.trial` (the picks of a scene with retries),
:mod:`.run` (config, resume, ``monitorgen grasp``), :mod:`.report` (table, pictures, GIF). This package may use
both the capture side (scene, render, realism, depth sensor) and the network (model.export.checkpoint,
model.export.predict).
"""
