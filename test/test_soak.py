# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench --soak``: the real node process fed at 30 Hz with malformed left images
and one outage; every malformed image the node received is rejected, and it recovers."""

import pytest

from edgestereo_ros.tools.bench.soak import MALFORMED_KINDS, soak
from edgestereo_ros.tools.cli import main


def test_soak_rejects_every_malformed_image_and_recovers(tiny_weights):
    report = soak(
        0.3,
        rate_hz=30.0,
        size=(160, 120),
        weights=tiny_weights,
        threads=1,
        malformed_every=5,
        outage_s=2.0,
        log=lambda _: None,
    )
    assert report["exit_code"] == 0
    assert report["malformed_sent"] >= 2 * len(MALFORMED_KINDS)
    lost = report["pairs_sent"] - report["left_frames_received"]
    assert report["malformed_sent"] - lost <= report["rejected_inputs"] <= report["malformed_sent"]
    assert report["pairs_published"] > 100
    assert report["outage"]["seconds"] == 2.0 and report["outage"]["recovery_s"] < 5.0
    assert report["per_minute"][0]["rss_mb"] > 50


def test_soak_refuses_bad_settings(tmp_path, capsys):
    assert main(["bench", "--soak", "0", "--out", str(tmp_path)]) == 2
    assert "--soak MINUTES" in capsys.readouterr().err
    with pytest.raises(ValueError, match="malformed_every"):
        soak(1.0, malformed_every=1)
