# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The command lines (``edgestereo ...``, the demo, the bench) over the library."""

__all__: list[str] = []
