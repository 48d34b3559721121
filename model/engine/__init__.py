"""The engine room: training EfficientPPS on a dataset into a run folder (torchvision's references/detection).

* :mod:`~model.engine.loop`: the training loop, ``train(dataset, out, config, resume)`` (what ``monitorgen
  train`` calls): epochs of ``train_one_epoch``, the validation through :mod:`model.evaluation`, the checkpoints;
* :mod:`~model.engine.run_folder`: ``RUN/`` (config.toml, checkpoint_best.pt, val_scores.json) and the checks
  made before anything is written to it;
* :mod:`~model.engine.resume`: the resume state in ``checkpoint_last.pt`` (optimiser, RNG states, position in
  the epoch): a stopped run resumes exactly;
* :mod:`~model.engine.distributed`: one process or several under ``torchrun`` (DDP), and the device;
* :mod:`~model.engine.optim`: AdamW, the warm-up + cosine lr schedule, the GradScaler, built for a config;
* :mod:`~model.engine.ema`: the training's weight average;
* :mod:`~model.engine.log`: ``RUN/log.csv`` and the lines on stderr.

Uses the network, its data, :mod:`model.evaluation` and the checkpoint format (:mod:`model.export.checkpoint`);
nothing in ``model`` imports the engine. Must not import capture, render or mask, or any monitorgen job.
"""
