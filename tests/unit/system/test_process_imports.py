"""What each process loads: its real startup path in a fresh interpreter, checked against an
allow-list (issue 12: the serving path loads only what it serves).

The import contracts (pyproject.toml) check the static graph; this checks the running process,
where a lazy import inside a function, a package ``__init__`` or a settings default counts too.
Each scenario runs import_probe.py in a subprocess: the `fleetsight` parser, the system settings,
then the service built as `fleetsight run` builds it (models loaded) or the supervisor as
`fleetsight up` builds it. A failure lists what was loaded against the allow-list and the chain
of importers that pulled it in, first fleetsight module included.
"""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from support import REPO, clean_environment

PROBE = Path(__file__).with_name("import_probe.py")
_PERCEPTION = ("camera", "detector", "pose", "tracker", "robots")  # the arena: its own group
# The robot registry's models and YAML: data every process may read (the gateway names the classes
# a `class` filter may take from it); the rest of fleetsight.robots (meshes, mirror) is
# perception's.
_REGISTRY = "fleetsight.robots.registry"


def _package(root: str) -> Callable[[str], bool]:
    return lambda module: module == root or module.startswith(root + ".")


def _settings_leaf(module: str) -> bool:
    """A settings module (fleetsight.<pkg>.settings, fleetsight.<pkg>.<sub>.settings): a leaf any
    process may load (the system settings contain them all)."""
    return "settings" in module.split(".")[1:]


def _arena_implementation(module: str) -> bool:
    """The simulator itself; not its settings leaf, which a sim camera's settings contain."""
    return _package("fleetsight.arena")(module) and not _settings_leaf(module)


def _training_or_evaluation(module: str) -> bool:
    parts = module.split(".")
    return (
        parts[0] == "fleetsight"
        and any(part in ("train", "evaluation", "finetune") for part in parts[1:])
        and not _settings_leaf(module)
    )


def _perception_implementation(module: str) -> bool:
    """Any perception module (or the robot registry behind it) but a settings leaf."""
    parts = module.split(".")
    return (
        len(parts) > 2
        and parts[0] == "fleetsight"
        and parts[1] in _PERCEPTION
        and not _settings_leaf(module)
        and module != _REGISTRY
    )


WATCHED: dict[str, Callable[[str], bool]] = {
    "torch": _package("torch"),
    "cv2": _package("cv2"),
    "scipy": _package("scipy"),
    "onnxruntime": _package("onnxruntime"),
    "arena implementation": _arena_implementation,
    "training/evaluation code": _training_or_evaluation,
}
"""What a process may load only where its allow-list says so. Two kinds of fleetsight module count
by what they import, not by themselves: packages (importing fleetsight.arena.settings runs
fleetsight/arena/__init__.py) and the command-line modules every `fleetsight` process imports to
build its parser (cli.py: they import nothing heavy until their command runs)."""
_CLI_MODULES = ("commands", "eval_commands", "cli")


@dataclass(frozen=True)
class Scenario:
    probe: tuple[str, ...]
    """import_probe.py's arguments; "{config}" stands for the scenario's config file."""
    allowed: frozenset[str]
    """Names from WATCHED this process may load."""
    config: str = "default"
    no_perception: bool = False
    """Also refuse every perception module but settings leaves (the gateway, the supervisor)."""


SCENARIOS = {
    "gateway": Scenario(("run", "gateway", "{config}"), frozenset(), no_perception=True),
    "supervisor-up": Scenario(("up", "{config}"), frozenset(), no_perception=True),
    "camera-sim": Scenario(
        ("run", "camera", "{config}"), frozenset({"arena implementation", "cv2"})
    ),
    "detector-torch": Scenario(("run", "detector", "{config}"), frozenset({"torch", "cv2"})),
    "detector-onnx": Scenario(
        ("run", "detector", "{config}"), frozenset({"cv2", "onnxruntime"}), config="onnx"
    ),
    # `profile: fast`: the shipped weights' export, read from the cache (onnx_cache.py).
    "detector-fast": Scenario(
        ("run", "detector", "{config}"), frozenset({"cv2", "onnxruntime"}), config="fast"
    ),
    # PnP-FT's pose refinement (pose/refinement.py) solves with scipy.optimize.
    "pose": Scenario(("run", "pose", "{config}"), frozenset({"cv2", "scipy"})),
    # DeepSORT's assignment (scipy.optimize.linear_sum_assignment) and its gate (scipy.stats.chi2).
    "tracker": Scenario(("run", "tracker", "{config}"), frozenset({"scipy"})),
}
CLIENT_SCRIPTS = sorted((REPO / "clients").rglob("*.py"))
CLIENT_FORBIDDEN = ("torch", "cv2", "scipy", "onnxruntime")


@dataclass(frozen=True)
class ProcessImports:
    modules: frozenset[str]
    packages: frozenset[str]
    importers: dict[str, str | None]
    """module -> the module whose code first asked for it, in import order."""
    requested: dict[str, str]
    """package -> the submodule its importer asked for, where that loaded the package."""

    def _counted(self, module: str) -> bool:
        if not module.startswith("fleetsight."):
            return True
        return module not in self.packages and module.rsplit(".", 1)[-1] not in _CLI_MODULES

    def chain(self, module: str) -> list[str]:
        """[cv2, fleetsight.common.calibration, ..., __main__]: who pulled ``module`` in."""
        links = [module]
        while (importer := self.importers.get(links[-1])) and importer not in links:
            links.append(importer)
        return links

    def offences(self, group: str, watched: Callable[[str], bool]) -> str | None:
        """What of the watched group the process loaded and the chain that pulled in the first
        of it; None if it loaded none."""
        loaded = sorted(m for m in self.modules if watched(m) and self._counted(m))
        if not loaded:
            return None
        first = next((module for module in self.importers if module in loaded), loaded[0])
        chain = self.chain(first)
        culprit = next(
            (m for m in chain if m.startswith("fleetsight") and m not in loaded),
            "no fleetsight module",
        )
        shown = ", ".join(loaded[:6]) + (
            f", ... ({len(loaded)} modules)" if len(loaded) > 6 else ""
        )
        links = [
            f"{m} (importing {self.requested[m]})" if m in self.requested else m for m in chain
        ]
        return f"{group}: {shown}\n      pulled in by {culprit}: {' <- '.join(links)}"


def probe(*arguments: str, environment: dict[str, str] | None = None) -> ProcessImports:
    result = subprocess.run(
        [sys.executable, str(PROBE), *arguments],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**clean_environment(), **(environment or {})},
        timeout=240,
    )
    assert result.returncode == 0, f"the probe failed ({arguments}):\n{result.stderr[-4000:]}"
    report = json.loads(result.stdout.strip().splitlines()[-1])
    return ProcessImports(
        frozenset(report["modules"]),
        frozenset(report["packages"]),
        report["importers"],
        report["requested"],
    )


@pytest.fixture(scope="module")
def configs(tmp_path_factory, shipped_onnx: Callable[[], Path]) -> Callable[[str], Path]:
    """Config files by name: the built-in demo ("default"), the ONNX backend ("onnx"), or the
    fast profile ("fast", its export in the cache folder beside the file, _onnx_cache)."""
    folder = tmp_path_factory.mktemp("configs")

    def config(name: str) -> Path:
        path = folder / f"{name}.yaml"
        if not path.exists():
            sections: dict[str, object] = {}
            if name == "onnx":
                weights = str(shipped_onnx())
                sections = {"detector": {"model": {"backend": "onnx", "weights": weights}}}
            if name == "fast":
                from fleetsight.detector.onnx_cache import shipped_fingerprint

                cache = _onnx_cache(path) / shipped_fingerprint()
                cache.mkdir(parents=True)
                for exported in shipped_onnx().parent.glob("*.onnx"):
                    shutil.copy(exported, cache / exported.name)
                sections = {"profile": "fast"}
            path.write_text(yaml.safe_dump(sections))
        return path

    return config


def _onnx_cache(config: Path) -> Path:
    return config.parent / "onnx-cache"


@pytest.mark.parametrize("name", SCENARIOS)
def test_a_process_loads_only_what_its_allow_list_names(name: str, configs) -> None:
    from fleetsight.detector.onnx_cache import CACHE_ENV

    scenario = SCENARIOS[name]
    config = str(configs(scenario.config))
    imports = probe(
        *(config if argument == "{config}" else argument for argument in scenario.probe),
        environment={CACHE_ENV: str(_onnx_cache(Path(config)))},
    )
    refused = {group: test for group, test in WATCHED.items() if group not in scenario.allowed}
    if scenario.no_perception:
        refused["perception modules"] = _perception_implementation
    offences = [
        line
        for group, watched in refused.items()
        if (line := imports.offences(group, watched)) is not None
    ]
    if offences:
        allowed = ", ".join(sorted(scenario.allowed)) or "none"
        pytest.fail(
            f"`{name}` loads what its allow-list refuses (allowed here: {allowed}):\n    "
            + "\n    ".join(offences),
            pytrace=False,
        )


@pytest.mark.parametrize("script", CLIENT_SCRIPTS, ids=lambda path: path.name)
def test_a_client_script_imports_no_perception_and_no_torch_cv2_or_scipy(script: Path) -> None:
    """Statically (every import statement, lazy ones in functions too) and when imported."""
    named = set()
    for node in ast.walk(ast.parse(script.read_text(), filename=str(script))):
        if isinstance(node, ast.Import):
            named.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            named.add(node.module)
    watched = {root: _package(root) for root in CLIENT_FORBIDDEN}
    watched["arena implementation"] = _arena_implementation
    watched["perception modules"] = _perception_implementation
    static = sorted(m for m in named if any(test(m) for test in watched.values()))
    assert not static, f"{script.relative_to(REPO)} imports {', '.join(static)}"
    imports = probe("script", str(script))
    offences = [line for group, test in watched.items() if (line := imports.offences(group, test))]
    if offences:
        pytest.fail(
            f"{script.relative_to(REPO)} loads:\n    " + "\n    ".join(offences), pytrace=False
        )
