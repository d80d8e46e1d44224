# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Every source file names its licence, as ament_copyright asks of a ROS package: an SPDX
identifier matching package.xml's licence, and a copyright line, at the top."""

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _sources() -> list[Path]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.py", "*.sh"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return [REPO / name for name in listed + [".ci/run"] if (REPO / name).is_file()]


def test_every_source_file_carries_the_packages_licence():
    licence = re.search(r"<license>([^<]+)</license>", (REPO / "package.xml").read_text())[1]
    sources = _sources()
    assert len(sources) > 100
    missing = [
        str(path.relative_to(REPO))
        for path in sources
        if f"# SPDX-License-Identifier: {licence}\n# Copyright "
        not in "".join(path.read_text().splitlines(keepends=True)[:3])
    ]
    assert missing == [], f"files without the SPDX header: {missing}"
