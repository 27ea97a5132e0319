"""The wheel and the sdist: built offline, complete, and working with no repository beside them.

The build uses the environment's own setuptools (``python -m build --no-isolation``, the
``dev`` extra), from a copy of the files a release is built from. The wheel is installed,
not editable, into a new virtual environment whose only other packages are this
environment's (its site-packages as a plain path: their ``.pth`` files, such as the
repository's editable install, are not run), and used from an empty folder.
"""

import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

import pyclik

ROOT = Path(__file__).resolve().parents[1]
RELEASE_FILES = ("pyproject.toml", "README.md", "LICENSE")
RELEASE_FOLDERS = ("src", "examples")
NAME = f"pyclik-{pyclik.__version__}"


def shipped_examples() -> list[str]:
    """The files of examples/, as the package holds them."""
    return sorted(
        f"pyclik/data/examples/{path.relative_to(ROOT / 'examples').as_posix()}"
        for path in (ROOT / "examples").rglob("*")
        if path.is_file() and "__pycache__" not in path.parts
    )


def run(*args: str | Path, cwd: Path, timeout: float = 900.0) -> str:
    """Run a command without the caller's PYTHONPATH; its stdout, or fail with its output."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    done = subprocess.run(
        [str(arg) for arg in args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert done.returncode == 0, f"{args}:\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def dist(tmp_path_factory: pytest.TempPathFactory) -> Path:
    source = tmp_path_factory.mktemp("source")
    for name in RELEASE_FILES:
        shutil.copy2(ROOT / name, source / name)
    junk = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in RELEASE_FOLDERS:
        shutil.copytree(ROOT / name, source / name, symlinks=True, ignore=junk)
    out = tmp_path_factory.mktemp("dist")
    run(sys.executable, "-m", "build", "--no-isolation", "--outdir", out, source, cwd=source)
    return out


def test_the_wheel_holds_the_package_data_and_metadata(dist: Path) -> None:
    with zipfile.ZipFile(dist / f"{NAME}-py3-none-any.whl") as wheel:
        names = set(wheel.namelist())
        metadata = Parser().parsestr(wheel.read(f"{NAME}.dist-info/METADATA").decode())
        entry_points = wheel.read(f"{NAME}.dist-info/entry_points.txt").decode()
    assert {"pyclik/py.typed", "pyclik/data/humanoid_upper_body.yaml"} <= names
    assert set(shipped_examples()) <= names
    assert "pyclik/data/examples/quickstart.py" in names
    assert f"{NAME}.dist-info/licenses/LICENSE" in names
    assert metadata["Version"] == pyclik.__version__
    assert metadata["License-Expression"] == "MIT"
    assert "pyclik = pyclik.cli:main" in entry_points


def test_the_sdist_holds_the_sources_and_the_license(dist: Path) -> None:
    with tarfile.open(dist / f"{NAME}.tar.gz") as sdist:
        members = {member.name: member for member in sdist.getmembers()}
    for name in ("LICENSE", "README.md", "pyproject.toml", "src/pyclik/py.typed"):
        assert f"{NAME}/{name}" in members
    quickstart = members[f"{NAME}/src/pyclik/data/examples/quickstart.py"]
    assert quickstart.isfile()  # the files themselves, not the link to examples/


def test_twine_check_passes(dist: Path) -> None:
    output = run(sys.executable, "-m", "twine", "check", "--strict", *dist.iterdir(), cwd=dist)
    assert output.count("PASSED") == 2


@pytest.mark.heavy
def test_the_installed_wheel_works_alone(dist: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv, cwd=tmp_path)
    python = venv / "bin" / "python"
    site = Path(
        run(
            python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=tmp_path
        ).strip()
    )
    # Where this environment's packages are, and not the repository's sources on the path.
    dependencies = [entry for entry in sys.path if Path(entry).name == "site-packages"]
    (site / "dependencies.pth").write_text("\n".join(dependencies) + "\n")
    wheel = dist / f"{NAME}-py3-none-any.whl"
    run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        python,
        "install",
        "--no-deps",
        "--no-index",
        wheel,
        cwd=tmp_path,
    )

    work = tmp_path / "work"
    work.mkdir()
    where = run(python, "-c", "import pyclik; print(pyclik.__file__)", cwd=work).strip()
    assert Path(where).is_relative_to(site)
    pyclik_command = venv / "bin" / "pyclik"
    copied = run(pyclik_command, "examples", cwd=work)
    assert f"Copied {len(list((ROOT / 'examples').glob('*.py')))} examples" in copied
    output = run(python, "pyclik-examples/quickstart.py", "figures", cwd=work)
    assert "max position error" in output
    assert (work / "figures" / "quickstart.png").stat().st_size > 10_000
    reproduced = run(
        pyclik_command, "reproduce", "--no-floor", "--no-sweep", "--no-animation", cwd=work
    )
    assert "Claims" in reproduced
    assert (work / "results" / "metrics.json").is_file()
    assert (work / "results" / "fig6_set2_kp2.png").is_file()
