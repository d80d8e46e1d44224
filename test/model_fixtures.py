"""Tiny network configs shared by the model tests."""
from edgestereo_ros.model import build_model

TINY = dict(
    backbone=(4, 4, 4, 4, 4), reduced_width=4, mixed_width=8, context_width=2,
    encoder=(8, 8, 8, 8, 8), decoder=(8, 8, 8, 8, 8, 4), edge_side_width=2,  # like lite: the pyramid stops at 1/2
)


FULL_SIZE = dict(decoder=(8, 8, 8, 8, 8, 4, 4), finest_scale=1)  # the paper's pyramid, up to full size


def tiny_model(**overrides):
    return build_model("lite", **{**TINY, **overrides})
