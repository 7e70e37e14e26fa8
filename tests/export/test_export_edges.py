"""Edges of the exporters the format tests leave open (found by the mutation pass)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imac.export import render_layer, write_ros_map


@pytest.mark.parametrize("res", [0.0, -0.05, float("nan"), float("inf")])
def test_ros_map_refuses_a_resolution_that_is_not_positive_and_finite(tmp_path: Path,
                                                                      res: float) -> None:
    with pytest.raises(ValueError, match="resolution"):
        write_ros_map(np.zeros((2, 2), np.int8), tmp_path / "m", resolution=res,
                      origin=(0.0, 0.0))


def test_probability_render_maps_vmin_vmax_to_the_ends_of_the_scale() -> None:
    # grey_r: 0 is white, 1 black; with vmin 0.2, vmax 0.6: 0.2 -> white, 0.4 -> mid, 0.6 ->
    # black, beyond clipped
    a = np.array([[0.2, 0.4, 0.6, 0.9]])
    px = render_layer(a, kind="probability", vmin=0.2, vmax=0.6)[0, :, 0].astype(int)
    assert px[0] == 255 and px[2] == 0 and px[3] == 0
    assert abs(px[1] - 127) <= 1
