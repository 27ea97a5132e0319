import pytest

from helpers import TALOS_URDF, limited_humanoid_tree
from pyclik.robot.tree import KinematicTree


@pytest.fixture(scope="module")
def dual() -> KinematicTree:
    """Both humanoid arms on the torso, with limits (:func:`limited_humanoid_tree`)."""
    return limited_humanoid_tree()


@pytest.fixture(scope="module")
def talos() -> KinematicTree:
    """Talos, whole, on a floating base."""
    return KinematicTree.from_urdf(TALOS_URDF, floating_base=True)
