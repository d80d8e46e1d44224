# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The managed node, driven through every transition by a manager over DDS: the standard
``edgestereo/change_state`` and ``edgestereo/get_state`` services of lifecycle_msgs."""

import time

import numpy as np
import pytest
from conftest import Rig, random_pair
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter

from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.ros.lifecycle_node import EdgeStereoLifecycleNode


class Manager:
    """A lifecycle manager on the rig's peer node."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.change = rig.peer.create_client(ChangeState, "edgestereo/change_state")
        self.get = rig.peer.create_client(GetState, "edgestereo/get_state")
        assert self.change.wait_for_service(timeout_sec=30)
        assert self.get.wait_for_service(timeout_sec=30)

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.rig.wait_for(future.done), "the lifecycle service did not answer"
        return future.result()

    def state(self) -> int:
        return self._call(self.get, GetState.Request()).current_state.id

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return self._call(self.change, request).success


def _node(context, weights) -> EdgeStereoLifecycleNode:
    values = {"weights": str(weights), "num_threads": 1, "input_qos": "reliable"}
    return EdgeStereoLifecycleNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]
    )


@pytest.fixture
def managed(context, tiny_weights):
    rig = Rig(context, _node(context, tiny_weights), connect=False)
    yield rig, Manager(rig)
    rig.close()


def _send_pairs(rig: Rig, first_ns: int, count: int) -> None:
    left, right = random_pair(64, 96, 4)
    for i in range(count):
        rig.send_pair(first_ns + i * 10_000_000, left, right)
        time.sleep(0.05)


def _quiet(rig: Rig, topic: str, seconds: float = 1.5) -> bool:
    before = len(rig.messages(topic))
    time.sleep(seconds)
    return len(rig.messages(topic)) == before


def test_every_transition_over_dds(managed):
    rig, manager = managed
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert rig.node.predictor is None and _quiet(rig, "diagnostics")

    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    status, values = rig.wait_status(lambda v: v.get("lifecycle state") == "inactive")
    assert status.message.startswith("inactive (lifecycle): not processing")
    assert rig.wait_for(lambda: rig.node.pub_disparity.get_subscription_count() > 0)
    _send_pairs(rig, 1_000_000_000, 3)
    assert _quiet(rig, "disparity")

    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_ACTIVE
    assert rig.wait_for(rig.connected)
    _send_pairs(rig, 2_000_000_000, 3)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 1)
    rig.wait_status(lambda v: v.get("lifecycle state") == "active")

    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert rig.node.predictor is not None  # the model is kept
    time.sleep(0.3)
    _send_pairs(rig, 3_000_000_000, 3)
    assert _quiet(rig, "disparity")
    _, values = rig.wait_status(lambda v: v.get("lifecycle state") == "inactive")
    # every matched pair is accounted for: published, dropped, rejected or idle
    accounted = sum(
        int(values[k])
        for k in (
            "pairs published",
            "dropped pairs",
            "rejected inputs",
            "idle pairs (no subscribers)",
        )
    )
    assert accounted == int(values["pairs matched"]) > 0

    assert manager.transition(Transition.TRANSITION_ACTIVATE)  # and again
    assert rig.wait_for(rig.connected)
    published = len(rig.messages("disparity"))
    _send_pairs(rig, 4_000_000_000, 3)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) > published)

    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert rig.node.predictor is None
    assert _quiet(rig, "diagnostics")

    assert manager.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert manager.state() == State.PRIMARY_STATE_FINALIZED


def test_shutdown_from_active_stops_the_workers(managed):
    rig, manager = managed
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.wait_for(rig.connected)
    _send_pairs(rig, 1_000_000_000, 2)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 1)
    assert manager.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert manager.state() == State.PRIMARY_STATE_FINALIZED
    assert rig.node.predictor is None and not rig.node.processing
    assert not any(worker.is_alive() for worker in rig.node._workers)


def test_bad_weights_fail_configure_with_the_reason(context, tmp_path, capfd):
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(b"not a weights file")
    rig = Rig(context, _node(context, bad), connect=False)
    try:
        manager = Manager(rig)
        assert not manager.transition(Transition.TRANSITION_CONFIGURE)
        assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
        log = capfd.readouterr().err
        assert "configure failed" in log and "broken.safetensors" in log
    finally:
        rig.close()


def test_outputs_are_the_predictors(managed, tiny_weights):
    """The managed node publishes on the same topics exactly what StereoPredictor gives."""
    rig, manager = managed
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.wait_for(rig.connected)
    left, right = random_pair(64, 96, 4)
    rig.send_pair(5_000_000_000, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 1)
    managed_disp = rig.messages("disparity")[0].image
    expected, _ = StereoPredictor.from_pretrained(tiny_weights).predict(left, right)
    got = np.frombuffer(bytes(managed_disp.data), np.float32).reshape(64, 96)
    np.testing.assert_allclose(got, expected, atol=1e-4)
