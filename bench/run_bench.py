# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench`` as a plain script: ``python bench/run_bench.py --out out/bench [options]``.

Takes the options of ``edgestereo bench`` (``--help`` lists them); see bench/README.md.
"""

import sys

from edgestereo_ros.tools.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
