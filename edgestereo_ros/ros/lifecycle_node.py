# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""EdgeStereoLifecycleNode: the edgestereo node as a managed (lifecycle) node, as Nav2 runs its
nodes. Node name, parameters and topics are exactly EdgeStereoNode's; it starts unconfigured and
publishes nothing until a manager configures and activates it through the standard
``<node>/change_state`` service (lifecycle_msgs).

- configure: load and check the weights, declare the (lifecycle) publishers and /diagnostics;
  bad weights fail the transition with the reason in the log;
- activate: subscribe and process;
- deactivate: unsubscribe and stop; the waiting pair and any pair in inference are dropped
  and counted; the model stays loaded;
- cleanup: free the model and the publishers;
- shutdown: from any state, whatever of the above is needed.
"""

from __future__ import annotations

import sys

from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from ..model import WeightsError
from .node import EdgeStereoNode, spin_node

__all__ = ["EdgeStereoLifecycleNode", "main"]


class EdgeStereoLifecycleNode(LifecycleNodeMixin, EdgeStereoNode):
    """The managed ``edgestereo`` node; ``kwargs`` go to ``Node``."""

    def __init__(self, **kwargs) -> None:
        EdgeStereoNode.__init__(self, start=False, **kwargs)
        LifecycleNodeMixin.__init__(self)

    def _make_publisher(self, *args, **kwargs):
        return self.create_lifecycle_publisher(*args, **kwargs)

    def _destroy_output(self, pub) -> None:
        self.destroy_lifecycle_publisher(pub)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.configure_pipeline()
        except (WeightsError, ParameterException) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self.predictor = None
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f"configured: {self.predictor.name} from {self.predictor.source}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # enables the lifecycle publishers
        self.activate_pipeline()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate_pipeline()
        self.get_logger().info("deactivated: not processing; the model stays loaded")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.cleanup_pipeline()
        self.get_logger().info("cleaned up: model freed")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.processing:
            self.deactivate_pipeline()
        if self.predictor is not None:
            self.cleanup_pipeline()
        return TransitionCallbackReturn.SUCCESS

    def lifecycle_state(self) -> str | None:
        return self._state_machine.current_state[1]


def main(args: list[str] | None = None) -> int:
    return spin_node(EdgeStereoLifecycleNode, args)


if __name__ == "__main__":
    sys.exit(main())
