"""Install what you use: a fresh virtual environment with only ``swarmgen[data]`` (the
core plus the PyTorch loader, no MuJoCo, PyOpenGL, trimesh or matplotlib) reads a
dataset rendered by the full environment, and refuses the commands of the missing
extras with one line naming the extra (exit status 2).

The package is installed as built (not editable) from a copy of the sources, so a
module that imports a render or tools dependency on the reading path fails here.
Needs PyPI (torch_geometric, h5py, ...); torch comes from this machine's disk.
About 30 s with a warm pip cache."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.support import makefile_var
from tests.tools._data import small_config

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
TORCH = f"torch=={makefile_var('TORCH')}"  # the build `make install` installs (the Makefile pins it once)
ABSENT = ("mujoco", "OpenGL", "trimesh", "matplotlib", "pyrender", "torchvision")
FPS = small_config().render.frames_per_shard

READ = r"""
import importlib.util, json, sys
import numpy as np
import swarmgen
from swarmgen.data import EvalPolicy, SwarmDataset, SwarmLoader

root, out, index = sys.argv[1], sys.argv[2], int(sys.argv[3])
present = [m for m in sys.argv[4].split(",") if importlib.util.find_spec(m) is not None]
policy = EvalPolicy("full", types=("mb+sn",), levels=(1,))
clean = SwarmDataset(root, split="all")
stored = SwarmDataset(root, split="all", corruption=policy, variants="stored")
computed = SwarmDataset(root, split="all", corruption=policy, variants="on_the_fly")
s, v, c = clean[index], stored[index], computed[index]
batch = next(iter(SwarmLoader(clean, batch_size=2)))
np.savez(out, images=s.rgb.numpy(), segmentation=s.segmentation.numpy(), depth=s.depth.numpy(),
         frame=s.frame.numpy(), drone=s.drone.numpy(), stored=v.rgb.numpy(), computed=c.rgb.numpy(),
         batch_images=batch.rgb.numpy(), batch_graphs=np.asarray(batch.num_graphs))
print(json.dumps({"package": swarmgen.__file__, "present": present, "frames": len(clean)}))
"""


def _env(venv: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return env


def _run(cmd, cwd, env, timeout=600):
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """6 drones x 12 frames at 48x40 in 3 blosc shards, with mb+sn stored at intensity 1
    (rendered by this, the full, environment)."""
    from swarmgen.pipeline.corrupt import corrupt_dataset
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("install") / "ds"
    render_dataset(small_config(), out, progress=False)
    corrupt_dataset(out, ["mb+sn"], [1], progress=False)
    return out


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    """A new virtual environment with torch (from disk) and ``swarmgen[data]`` from a copy
    of the sources, installed as a wheel."""
    base = tmp_path_factory.mktemp("venv")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "swarmgen", src / "swarmgen", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    venv = base / "venv"
    env = _env(venv)
    res = _run([sys.executable, "-m", "venv", venv], base, env)
    assert res.returncode == 0, res.stderr
    pip = [venv / "bin" / "python", "-m", "pip", "install", "-q", "--no-compile", "--disable-pip-version-check"]
    for what in ([TORCH], [f"{src}[data]"]):
        res = _run(pip + what, base, env)
        assert res.returncode == 0, f"pip install {what}: {res.stderr[-3000:]}"
    shutil.rmtree(src)  # the installed package must stand on its own
    return venv


def _shard_view(root: Path, frame: int, name: str = "rgb", variant: str | None = None) -> np.ndarray:
    """All drones' ``name`` at global ``frame``, read with h5py from the shard files."""
    folder = root if variant is None else root / "variants" / variant
    with h5py.File(folder / f"shard-{frame // FPS:05d}.h5", "r") as f:
        import hdf5plugin  # noqa: F401  (blosc filter)

        return f[name][frame % FPS]


def test_a_data_only_environment_reads_the_dataset(venv, dataset, tmp_path):
    out = tmp_path / "sample.npz"
    res = _run([venv / "bin" / "python", "-c", READ, dataset, out, 5, ",".join(ABSENT)], tmp_path, _env(venv))
    assert res.returncode == 0, res.stderr[-3000:]
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert Path(info["package"]).is_relative_to(venv), info  # the installed wheel, not this checkout
    assert info["present"] == [], f"swarmgen[data] pulled in {info['present']}"
    assert info["frames"] == small_config().trajectory.frames

    got = np.load(out)
    frame = int(got["frame"][0])
    assert frame == 5 and got["drone"].tolist() == list(range(small_config().trajectory.drones))
    # the stored bytes, as h5py reads them here: (N, H, W, 3) -> (N, 3, H, W)
    np.testing.assert_array_equal(got["images"], _shard_view(dataset, frame).transpose(0, 3, 1, 2))
    np.testing.assert_array_equal(got["segmentation"], _shard_view(dataset, frame, "segmentation"))
    depth = _shard_view(dataset, frame, "depth")
    valid = np.isfinite(depth) & (depth > 0)
    np.testing.assert_array_equal(got["depth"][:, 0][valid], depth[valid])
    # the stored corrupted variant, and the same corruption computed in memory (OpenCV + SciPy of [data])
    variant = _shard_view(dataset, frame, variant="mb+sn-1").transpose(0, 3, 1, 2)
    np.testing.assert_array_equal(got["stored"], variant)
    np.testing.assert_array_equal(got["computed"], variant)
    assert not np.array_equal(variant, got["images"])
    # one PyG batch of two frames: frames 0 and 1, drones stacked
    assert int(got["batch_graphs"]) == 2
    first = np.concatenate([_shard_view(dataset, f) for f in (0, 1)]).transpose(0, 3, 1, 2)
    np.testing.assert_array_equal(got["batch_images"], first)


@pytest.mark.parametrize("argv, line", [
    (["render", "--out", "{out}", "--frames", "2", "--drones", "1"],
     "swarmgen: error: render needs mujoco; install it with pip install 'swarmgen[render]'"),
    (["train", "{data}", "--out", "{out}", "--epochs", "1"],
     "swarmgen: error: train needs torchvision; install it with pip install 'swarmgen[train]'"),
])
def test_commands_of_missing_extras_say_which_extra(venv, dataset, tmp_path, argv, line):
    out = tmp_path / "out"
    argv = [a.format(out=out, data=dataset) for a in argv]
    res = _run([venv / "bin" / "swarmgen", *argv], tmp_path, _env(venv), timeout=120)
    assert res.returncode == 2, res.stderr[-3000:]
    assert res.stderr.strip().splitlines() == [line]
    assert not out.exists()


def test_the_command_builds_its_parser_without_the_extras(venv, tmp_path):
    res = _run([venv / "bin" / "swarmgen", "corrupt", "--help"], tmp_path, _env(venv), timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "--intensities" in res.stdout and "mb+sn" in res.stdout
