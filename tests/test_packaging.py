"""How soarbench installs: one namespace (baselines/ and optimal/ as soarbench.baselines and soarbench.optimal), every
package folder and data file in the distribution, and a core that runs without the extras (soarbench.extras)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PROJECT["tool"]["setuptools"]
# what an install with no extra lacks (soarbench.extras.EXTRA_OF); the blocker makes each import of one fail
OPTIONAL = ("torch", "stable_baselines3", "safetensors", "yaml", "matplotlib", "jinja2", "aerofiles", "pandas",
            "pyarrow", "ray")
BLOCKER = f"""import sys
class _NotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {OPTIONAL!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, _NotInstalled())
"""


def test_no_top_level_baselines_or_optimal_is_installed(tmp_path):
    # from a folder outside the checkout (python -m pytest puts the checkout itself on sys.path)
    code = ("import importlib.util as u, importlib.resources as r\n"
            "print(u.find_spec('baselines'), u.find_spec('optimal'))\n"
            "print(u.find_spec('soarbench.baselines.td3') is not None)\n"
            "print((r.files('soarbench.optimal') / 'data' / 'references.json').is_file())\n")
    result = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True, cwd=tmp_path,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["None", "None", "True", "True"]


def test_every_package_folder_is_in_the_distribution():
    folders = {name: ROOT / path for name, path in SETUPTOOLS["package-dir"].items()}
    found = set()
    for name, folder in folders.items():
        for init in folder.rglob("__init__.py"):
            relative = init.parent.relative_to(folder).parts
            found.add(".".join((name, *relative)))
    assert found == set(SETUPTOOLS["packages"])
    assert {"soarbench.baselines", "soarbench.optimal"} <= found


def test_every_data_file_is_in_the_distribution():
    data = SETUPTOOLS["package-data"]
    folders = {"soarbench.baselines": ROOT / "baselines", "soarbench.optimal": ROOT / "optimal"}
    unlisted = []
    for package, folder in folders.items():
        listed = {path for pattern in data.get(package, []) for path in folder.glob(pattern)}
        unlisted += [f"{package}: {path.relative_to(folder)}"
                     for path in [*folder.glob("data/**/*"), *folder.glob("policies/**/*")]
                     if path.is_file() and "__pycache__" not in path.parts and path not in listed]
    assert not unlisted
    assert (ROOT / "optimal" / "data" / "references.json").is_file()


def test_the_extras_name_every_optional_dependency():
    from soarbench.extras import EXTRA_OF

    extras = PROJECT["project"]["optional-dependencies"]
    core = " ".join(PROJECT["project"]["dependencies"])
    assert set(EXTRA_OF) == set(OPTIONAL)
    for module, extra in EXTRA_OF.items():
        distribution = {"stable_baselines3": "stable-baselines3", "yaml": "pyyaml"}.get(module, module)
        assert any(requirement.startswith(distribution) for requirement in extras[extra]), (module, extra)
        assert distribution not in core
    assert extras["all"] == ["soarbench[rl,report,ray]"] and "soarbench[all]" in extras["dev"]


def _core_install(tmp_path: Path) -> Path:
    """A virtual environment whose interpreter has this one's packages but none of the extras: every
    interpreter started from it (a controller host too) blocks their imports. Its python."""
    import site
    import venv

    core = tmp_path / "core"
    venv.create(core, with_pip=False)
    python = core / "bin" / "python"
    packages = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                   capture_output=True, text=True, check=True).stdout.strip())
    (packages / "_soarbench_core_blocker.py").write_text(BLOCKER)
    (packages / "00-core-blocker.pth").write_text("import _soarbench_core_blocker\n")  # .pth files run sorted
    ours = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (packages / "zz-soarbench.pth").write_text("".join(f"import site; site.addsitedir({p!r})\n" for p in ours))
    return python


@pytest.mark.slow
def test_the_core_runs_without_the_extras(tmp_path):
    """Env, harness, suites and the results table need none of the extras; what needs one says which, in one line."""
    python = _core_install(tmp_path)
    env = {"PATH": str(python.parent) + ":/usr/bin:/bin", "HOME": str(tmp_path)}

    def soarbench(*args):
        return subprocess.run([str(python), "-m", "soarbench", *args], capture_output=True, text=True, cwd=tmp_path,
                              env=env, timeout=600)

    flown = soarbench("run", "--suite", "paper-t5", "--controller", "all", "--results", "r")
    assert flown.returncode == 0, flown.stderr[-2000:]
    assert "note: not flown by 'all': td3 needs" in flown.stderr and "pip install 'soarbench[rl]'" in flown.stderr
    assert "pilot-centring" in soarbench("results", "r").stdout
    for args, extra in ((("report", "r", "--out", "report"), "report"),
                        (("export", "r", "--out", "r.parquet", "--format", "parquet"), "report")):
        result = soarbench(*args)
        (line,) = result.stderr.splitlines()
        assert result.returncode == 2 and line.startswith("error: ") and f"soarbench[{extra}]" in line, result.stderr
    assert not (tmp_path / "report").exists() and not (tmp_path / "r.parquet").exists()
    episode = ("import gymnasium as gym, soarbench\n"
               "env = gym.make('soarbench/ThermalSoaring-v2')\n"
               "env.reset(seed=0)\n"
               "print(env.step(env.action_space.sample())[1] != 0.0)\n"
               "try:\n"
               "    soarbench.load_results('r')\n"
               "except ImportError as error:\n"
               "    print(error)\n")
    result = subprocess.run([str(python), "-c", episode], capture_output=True, text=True, cwd=tmp_path, env=env,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.splitlines() == [
        "True", "a results DataFrame needs pandas, which is not installed: pip install 'soarbench[report]'"]
