"""Composites from the monitor's own mattes: labelled objects laid, with their exact opacity, over other
capture frames and over each other. ``monitorgen composite DATASET --out DATASET2``.

Each auto-labelled pose gives, per pixel, the opacity ``a`` (the dataset's matte, from the blue/black pair)
and the black frame ``I_K = a F + (1 - a) K``, with ``K`` the black screen's own light (its true level, not
0: backlight bleed and glare, filled in under the object from the screen around it by
:func:`monitorgen.mask.opacity.background_light`). So the object's premultiplied colour is

    P = a F = I_K - (1 - a) K

and the object over any frame ``X`` is ``P + (1 - a) X``; a second object over that is
``P2 + (1 - a2) (P1 + (1 - a1) X)``. Nothing is re-estimated: the matte is the one the labels came from, so
the object's soft edge blends into ``X`` exactly as it blended into the screens (no halo), and the colour
carries the camera's noise and blur of its own capture.

Rooms: :mod:`.cutout` (one instance's ``P``, ``a`` and labels from a pose), :mod:`.layout` (random turn,
scale and shift with a controlled overlap share; the composition and its labels), :mod:`.build` (the
command: a dataset in the monitor dataset's format, the source's images plus the composites, resumable).
Reads a dataset and its capture's black frames; never imports the network.
"""
