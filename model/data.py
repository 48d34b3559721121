"""Reading a dataset folder (``monitorgen mask`` output, or a test set in the same format) for the network.

Owns: checking a dataset folder for training, the train/val/test item lists from ``dataset.json``, one
item as the network's input (``[3, H, W]`` float in [0, 1], :func:`image_tensor`) plus targets built by
:func:`model.targets.targets_from_label_map` after :mod:`model.augment`, and the epoch samplers.
Reads files only (never writes); imports only ``monitorgen.labels``, ``monitorgen.io``, ``monitorgen.errors``,
``monitorgen.taxonomy`` and ``monitorgen.formats`` from monitorgen (the dataset format is read from its JSON, not from
monitorgen.dataset, which would pull in the mask pipeline); the classes and parts a dataset carries are read
by the format's one reader, :func:`monitorgen.formats.dataset.dataset_taxonomy`.

Augmentation randomness is a pure function of ``(seed, epoch, index)``: the sampler yields ``(index, epoch)``
keys and each item seeds its own generator from them, so the draws do not depend on the number of
DataLoader workers, their order, or on where a resumed run starts.
"""

from __future__ import annotations

import queue
import threading

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from monitorgen.errors import MonitorgenError
from monitorgen.formats.dataset import dataset_taxonomy
from monitorgen.io import read_image, read_json
from monitorgen.labels import LabelMap

from .augment import AugmentConfig, augment
from .targets import targets_from_label_map

DATASET_FORMAT = "monitorgen-dataset"


@dataclass(frozen=True)
class Item:
    """One image of a dataset: image and label paths, its pose and frame."""

    image: Path
    label: Path
    pose: str
    frame: int


def read_meta(root: str | Path) -> dict:
    """``root/dataset.json``, checked: a missing folder or a folder that is not a dataset is a one-line error."""
    root = Path(root)
    if not root.exists():
        raise MonitorgenError(f"{root}: no such dataset folder")
    if not root.is_dir():
        raise MonitorgenError(f"{root}: not a folder")
    path = root / "dataset.json"
    if not path.is_file():
        raise MonitorgenError(f"{root}: not a dataset (no dataset.json; make one with `monitorgen mask`)")
    meta = read_json(path)
    if not isinstance(meta, dict) or meta.get("format") != DATASET_FORMAT or not isinstance(meta.get("images"), list):
        raise MonitorgenError(f"{path}: not a monitorgen dataset")
    return meta


def items(root: str | Path, split: str, meta: dict | None = None) -> list[Item]:
    """The images of one split (``"train"``, ``"val"`` or ``"test"``) in file order; files must exist."""
    root = Path(root)
    meta = meta if meta is not None else read_meta(root)
    out = []
    for im in meta["images"]:
        if not isinstance(im, dict) or im.get("split") != split:
            continue
        try:
            item = Item(root / im["file"], root / im["label"], str(im.get("pose", "")), int(im.get("frame", 0)))
        except (KeyError, TypeError, ValueError):
            raise MonitorgenError(f"{root / 'dataset.json'}: an image record lacks 'file' or 'label'") from None
        for p in (item.image, item.label):
            if not p.is_file():
                raise MonitorgenError(f"{p}: listed in {root / 'dataset.json'} but missing")
        out.append(item)
    return out


def image_tensor(image: np.ndarray) -> torch.Tensor:
    """RGB uint8 (H, W, 3) -> float [3, H, W] in [0, 1], the network's input."""
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)


def sample_rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    """The augmentation generator of one item in one epoch."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(epoch, index)))


class TrainSet(Dataset):
    """Training images with targets, augmented; indexed by ``(index, epoch)`` keys (see :class:`EpochSampler`)."""

    def __init__(self, root: str | Path, augment_config: AugmentConfig | None = None, seed: int = 0,
                 split: str = "train", meta: dict | None = None) -> None:
        meta = meta if meta is not None else read_meta(root)
        self.items = items(root, split, meta)
        self.taxonomy = dataset_taxonomy(meta, Path(root) / "dataset.json")
        self.augment = augment_config or AugmentConfig(enabled=False)
        self.seed = seed

    def __len__(self) -> int:
        return len(self.items)

    def load(self, index: int, epoch: int = 0) -> tuple[np.ndarray, LabelMap]:
        """The (augmented) RGB image and label map of one item."""
        item = self.items[index]
        image = read_image(item.image)
        labels = LabelMap.read(item.label)
        if labels.shape != image.shape[:2]:
            raise MonitorgenError(f"{item.label}: size {labels.shape} differs from its image's {image.shape[:2]}")
        return augment(image, labels, self.augment, sample_rng(self.seed, epoch, index))

    def __getitem__(self, key) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        image, labels = self.load(index, epoch)
        return image_tensor(image), targets_from_label_map(labels, self.taxonomy)


class EvalSet(Dataset):
    """Images with their ground-truth label maps, unaugmented (validation and test sets)."""

    def __init__(self, root: str | Path, split: str = "val", meta: dict | None = None) -> None:
        self.items = items(root, split, meta)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, LabelMap]:
        item = self.items[index]
        return image_tensor(read_image(item.image)), LabelMap.read(item.label)


def epoch_indices(n: int, epoch: int, seed: int, rank: int = 0, world_size: int = 1) -> list[int]:
    """This rank's shuffled indices of one epoch, as :class:`torch.utils.data.DistributedSampler` makes them
    (permutation seeded by ``seed + epoch``, padded to a multiple of ``world_size``, every ``world_size``-th)."""
    from torch.utils.data import DistributedSampler

    sampler = DistributedSampler(range(n), num_replicas=world_size, rank=rank, shuffle=True, seed=seed)
    sampler.set_epoch(epoch)
    return list(sampler)


class EpochSampler(Sampler):
    """Yields ``(index, epoch)`` keys of one epoch's shard, skipping the first ``start`` (a resumed epoch)."""

    def __init__(self, n: int, epoch: int, seed: int, rank: int = 0, world_size: int = 1, start: int = 0) -> None:
        self.keys = [(i, epoch) for i in epoch_indices(n, epoch, seed, rank, world_size)][start:]

    def __len__(self) -> int:
        return len(self.keys)

    def __iter__(self):
        return iter(self.keys)


def prefetched(iterable, depth: int = 1):
    """Iterate ``iterable`` in a background thread, ``depth`` items ahead of the consumer (same items, same order).

    The loader's work (PNG decode, augmentation, targets: numpy and OpenCV, which release the GIL) overlaps
    the training step. An exception in the thread is raised in the consumer; closing the generator stops it.
    """
    items: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def produce() -> None:
        try:
            for item in iterable:
                while not stop.is_set():
                    try:
                        items.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            items.put((done, None))
        except BaseException as error:  # handed to the consumer, raised there
            items.put((done, error))

    thread = threading.Thread(target=produce, name="prefetch", daemon=True)
    thread.start()
    try:
        while True:
            item, error = items.get()
            if error is not None:
                raise error
            if item is done:
                return
            yield item
    finally:
        stop.set()
        while thread.is_alive():
            try:
                items.get_nowait()
            except queue.Empty:
                thread.join(timeout=0.1)


def collate(batch):
    """A list of (image, target) pairs -> (list of images, list of targets), as detection models take them."""
    return [b[0] for b in batch], [b[1] for b in batch]
