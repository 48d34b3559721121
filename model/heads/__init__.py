"""The network's heads: semantic (LSFE + DPC + MC), part (the same architecture, part classes) and instance
(Mask R-CNN from torchvision blocks). Heads read the FPN's pyramid and know nothing of one another."""
