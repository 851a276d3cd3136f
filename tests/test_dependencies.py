"""Every third-party module the package imports is declared in setup.cfg, so a fresh install runs
every path a user can take (SB3's progress bar, for one, needs rich, which nothing else pulls in)."""

import ast
import configparser
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# import name -> distribution name, where they differ
DISTRIBUTION = {"cv2": "opencv-python-headless", "yaml": "pyyaml", "stable_baselines3": "stable-baselines3",
                "PIL": "pillow"}
# modules imported only inside try/except ImportError on one kind of machine: amdsmi (zeus pulls it in)
# is imported only to find out whether Ray must be shielded from it (experiment.cluster.import_ray)
OPTIONAL: set[str] = {"amdsmi"}


def _declared() -> set[str]:
    cfg = configparser.ConfigParser()
    cfg.read(REPO / "setup.cfg")
    reqs = [r.strip() for r in cfg["options"]["install_requires"].splitlines()]
    return {re.split(r"[<>=!~ \[]", r)[0].lower() for r in reqs if r and not r.startswith("#")}


def _imported() -> set[str]:
    names = set()
    for f in (REPO / "cadence_bullet").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"cadence_bullet"} - OPTIONAL


def test_every_imported_package_is_declared():
    declared = _declared()
    missing = {m for m in _imported() if DISTRIBUTION.get(m, m).lower().replace("_", "-") not in declared}
    assert not missing, f"imported but not in setup.cfg install_requires: {sorted(missing)}"


def test_training_progress_bar_can_be_shown():
    from stable_baselines3.common.callbacks import ProgressBarCallback

    ProgressBarCallback()  # raises ImportError without tqdm and rich


def _locked() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version.strip()
    return pins


def test_the_environment_is_exactly_the_locked_set():
    """constraints.txt pins every package the install resolves (make lock writes it), and the
    install that ran this suite got exactly those versions: a fresh machine gets the same set."""
    from importlib.metadata import distributions

    pins = _locked()
    assert {"torch", "pybullet", "ray", "zeus", "stable-baselines3", "pytest"} <= set(pins)
    installed = {re.sub(r"[-_.]+", "-", d.metadata["Name"]).lower(): d.version for d in distributions()}
    ours = {"cadence-bullet", "amdsmi", "pip", "setuptools", "wheel"}  # the project, its stand-in, the installer
    assert {n: v.split("+")[0] for n, v in installed.items() if n not in ours} == pins  # torch's +cpu label aside


def test_import_ray_works_in_the_projects_environment():
    """zeus's AMD SMI bindings raise KeyError on import without libamd_smi.so, which Ray's GPU
    detection does not catch; the install puts a stand-in in their place (experiment/shims)."""
    import subprocess

    r = subprocess.run([sys.executable, "-c", "import ray, amdsmi"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "amdsmi is unusable here" in r.stderr, r.stderr  # ray imported, then amdsmi refused
    r = subprocess.run([sys.executable, "-c", "import ray; print(ray.__version__)"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == _locked()["ray"], r.stderr
