# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""retain_freed_memory: freed blocks stay in the heap instead of going back to the kernel."""

import subprocess
import sys

PROBE = r"""
import ctypes, sys
import numpy as np
from edgestereo_ros.stereo.allocator import retain_freed_memory

class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                 "fordblks", "keepcost")]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = MallInfo2
if sys.argv[1] == "retain":
    assert retain_freed_memory()
for _ in range(3):  # one inference's worth of camera-sized tensors, freed together at its end
    blocks = [np.ones(16 * 1024 * 1024, np.uint8) for _ in range(6)]
    del blocks
print(libc.mallinfo2().fordblks)
"""


def _free_bytes_in_heap(mode: str) -> int:
    return int(
        subprocess.run(
            [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True
        ).stdout
    )


def test_freed_camera_sized_blocks_stay_in_the_heap():
    assert _free_bytes_in_heap("retain") >= 96 * 1024 * 1024
    # glibc's default trims them off the heap again
    assert _free_bytes_in_heap("default") < 48 * 1024 * 1024
