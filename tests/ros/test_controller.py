import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import TALOS_URDF
from pyclik.paper import R_INITIAL
from pyclik.ros.arms import build_arms, load_arms
from pyclik.ros.controller import PATH_DEFAULTS, path_defaults, quaternion_xyzw


@pytest.mark.parametrize("seed", range(20))
def test_quaternion_matches_scipy(seed: int) -> None:
    rotation = Rotation.random(random_state=seed)
    expected = rotation.as_quat()
    expected = expected if expected[3] >= 0 else -expected
    np.testing.assert_allclose(quaternion_xyzw(rotation.as_matrix()), expected, atol=1e-12)


@pytest.mark.parametrize(
    "matrix",
    [
        np.eye(3),
        R_INITIAL,
        np.diag([1.0, -1.0, -1.0]),
        np.diag([-1.0, 1.0, -1.0]),
        np.diag([-1.0, -1.0, 1.0]),
    ],
)
def test_quaternion_at_the_branches(matrix: np.ndarray) -> None:
    x, y, z, w = quaternion_xyzw(matrix)
    np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), matrix, atol=1e-12)
    assert w >= 0.0


def test_paper_ellipse_defaults_go_to_the_humanoid_arms_only() -> None:
    assert path_defaults(load_arms(None)) == PATH_DEFAULTS
    model = {"urdf": str(TALOS_URDF), "base": "torso_2_link", "tip": "arm_right_7_link"}
    assert path_defaults(build_arms({"arms": {"right": {"model": model}}})) == {}
