"""Deployment of a trained EfficientPPS: the checkpoint file, the ONNX export, ONNX Runtime, predictions to files.

* :mod:`~model.export.checkpoint`: the checkpoint format (weights, the network's config and taxonomy, the
  trainer's extra, all plain data loadable with ``torch.load(weights_only=True)``), save / read / load;
* :mod:`~model.export.onnx_export`: ``monitorgen export``, the network as an ONNX graph;
* :mod:`~model.export.onnx_runtime`: that graph on ONNX Runtime, called like the eval-mode network;
* :mod:`~model.export.predict`: ``monitorgen predict``, label PNGs and overlay pictures of images.

Uses the network (:mod:`model.efficientpps`) and the data's input conversion (:func:`model.data.image_tensor`);
must not import the training engine, the evaluation or anything of monitorgen but its ground floor.
"""
