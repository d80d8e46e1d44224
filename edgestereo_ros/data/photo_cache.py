# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""A cache of free-licensed photographs and textures from the Debian archive, for synthetic scenes.

Wallpaper packages hold landscape and nature photos; game data packages hold surface textures
(rock, bark, bricks, wood, foliage). ``fetch_debian_photos`` downloads the packages with
``apt-get download`` (no install), unpacks them with ``dpkg-deb -x``, and keeps each distinct
image once, downscaled, as JPEG in the cache with a SOURCES.tsv naming its package (each
package's licence is in its ``usr/share/doc/PKG/copyright``). Nothing from the cache is shipped
or needed by the tests: the bundled photos of ``textures.py`` stay the default.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np

__all__ = ["DEBIAN_PACKAGES", "PhotoCacheError", "fetch_debian_photos", "load_photo_dir"]

DEBIAN_PACKAGES = (
    "supertuxkart-data",
    "plasma-workspace-wallpapers",
    "mate-backgrounds",
    "ukui-wallpapers",
)
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
# normal, specular and gloss maps, masks, icons and screenshots are not photographs
NOT_PHOTO = re.compile(
    r"(_nm|normal|_n\.|_spec|gloss|mask|icon|logo|screenshot|banner)", re.IGNORECASE
)


class PhotoCacheError(RuntimeError):
    """A package could not be fetched or unpacked, or a cache holds no readable image."""


def _run(command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=False)


def _download(package: str, work: Path) -> Path:
    """The package's .deb in ``work``; runs ``apt-get update`` once if the index lacks it."""
    result = _run(["apt-get", "download", package], work)
    if result.returncode != 0:
        _run(["apt-get", "update"], work)
        result = _run(["apt-get", "download", package], work)
    debs = sorted(work.glob(f"{package}_*.deb"))
    if result.returncode != 0 or not debs:
        raise PhotoCacheError(
            f"apt-get download {package} failed (is the Debian archive reachable, and are you "
            f"root?): {result.stderr.strip()[-300:]}"
        )
    return debs[-1]


def _average_hash(image: np.ndarray) -> np.ndarray:
    """An 8x8 mean-threshold hash (64 bools): one image at several resolutions hashes alike, up
    to a few bits."""
    small = cv2.resize(
        cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), (8, 8), interpolation=cv2.INTER_AREA
    )
    return (small > small.mean()).ravel()


def _seen(key: np.ndarray, hashes: list[np.ndarray], max_bits: int = 6) -> bool:
    """Whether an image with hash ``key`` is already among ``hashes`` (Hamming <= max_bits)."""
    return bool(hashes) and int(np.min(np.sum(np.asarray(hashes) != key, axis=1))) <= max_bits


def _readable_photo(path: Path, min_side: int) -> np.ndarray | None:
    """The image as BGR, or None where it is small, mostly transparent or a normal map."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 3 or min(image.shape[:2]) < min_side:
        return None
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.shape[2] == 4:
        if (image[..., 3] < 128).mean() > 0.05:
            return None
        image = image[..., :3]
    b, g, r = image.reshape(-1, 3).mean(axis=0)
    if b > 160 and b > 1.4 * r:  # a tangent-space normal map, (128, 128, 255) on average
        return None
    levels = (image[::4, ::4] // 16).reshape(-1, 3).astype(np.int64) @ (256, 16, 1)
    if np.bincount(levels).max() > 0.4 * len(levels):  # mostly one flat fill (a sprite sheet)
        return None
    return image


def _photos_in(root: Path) -> list[Path]:
    """Image files under ``root``, the largest first (so one image's best resolution wins)."""
    files = [
        p
        for p in root.rglob("*")
        if p.suffix.lower() in IMAGE_SUFFIXES and not NOT_PHOTO.search(p.name)
    ]
    return sorted(files, key=lambda p: -p.stat().st_size)


def fetch_debian_photos(
    cache: Path,
    packages: tuple[str, ...] = DEBIAN_PACKAGES,
    max_side: int = 1024,
    min_side: int = 256,
) -> int:
    """Fill ``cache`` with the distinct photographs of ``packages``, each at most ``max_side``
    px, and return how many it holds. Packages already listed in SOURCES.tsv are skipped."""
    cache.mkdir(parents=True, exist_ok=True)
    sources = cache / "SOURCES.tsv"
    lines = sources.read_text().splitlines() if sources.exists() else []
    done = {line.split("\t")[1] for line in lines}
    hashes = [_average_hash(cv2.imread(str(cache / line.split("\t")[0]))) for line in lines]
    for package in packages:
        if package in done:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            unpacked = work / "root"
            result = _run(["dpkg-deb", "-x", str(_download(package, work)), str(unpacked)], work)
            if result.returncode != 0:
                raise PhotoCacheError(f"dpkg-deb -x {package}: {result.stderr.strip()[-300:]}")
            for path in _photos_in(unpacked):
                image = _readable_photo(path, min_side)
                if image is None or _seen(key := _average_hash(image), hashes):
                    continue
                hashes.append(key)
                shrink = min(1.0, max_side / max(image.shape[:2]))
                image = cv2.resize(image, None, fx=shrink, fy=shrink, interpolation=cv2.INTER_AREA)
                name = f"{len(lines):05d}_{re.sub(r'[^A-Za-z0-9]+', '_', path.stem)[:40]}.jpg"
                cv2.imwrite(str(cache / name), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
                lines.append(f"{name}\t{package}\t{path.relative_to(unpacked)}")
        sources.write_text("".join(line + "\n" for line in lines))
    return len(lines)


def load_photo_dir(directory: Path) -> tuple[np.ndarray, ...]:
    """Every JPEG/PNG image in ``directory`` as H x W x 3 uint8 RGB."""
    photos = []
    for path in sorted(directory.iterdir()):
        if path.suffix.lower() in IMAGE_SUFFIXES:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is not None:
                photos.append(np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB)))
    if not photos:
        raise PhotoCacheError(
            f"photo directory {directory} holds no readable .jpg/.png image; fill it with "
            "`edgestereo photos DIR` or point the setting at another directory"
        )
    return tuple(photos)
