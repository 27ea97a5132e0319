import sys

import pytest

from pyclik.cli import main
from pyclik.errors import PyclikError
from pyclik.ros import import_rclpy


def test_without_rclpy_the_error_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "rclpy", None)  # import rclpy now raises ImportError
    with pytest.raises(PyclikError, match=r"install them with: pip install 'pyclik\[ros\]'"):
        import_rclpy()
    for command in (["ros", "controller"], ["ros", "sim-hw"]):
        assert main(command) == 2
        assert "pyclik: error: pyclik ros needs ROS 2 Jazzy" in capsys.readouterr().err


def test_import_pyclik_does_not_import_rclpy() -> None:
    import subprocess

    code = "import sys, pyclik, pyclik.cli, pyclik.ros.loop; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
