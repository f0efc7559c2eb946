"""deploy/, docker-compose.yml and .dockerignore, checked statically: no Docker engine (nor
`docker compose`) and no Kubernetes cluster where the tests run. What is checked against what:

* the compose file against the Compose Specification's JSON Schema (deploy/schemas/, with its
  source), every mounted host path exists, every command is a real `fleetsight` sub-command whose
  config loads, every image tag is pinned;
* the Kubernetes manifests with kubernetes-validate (the API schemas of Kubernetes 1.37, strict),
  the kustomization's files, the images and config maps they name;
* the Dockerfiles with hadolint, the files they copy, a non-root user, a healthcheck.
"""

import json
import re
import shlex
import shutil
import subprocess
import tomllib
from importlib.metadata import packages_distributions

import jsonschema
import pytest
import yaml
import zenoh
from support import REPO

from fleetsight.cli import build_parser
from fleetsight.common.settings import load_settings
from fleetsight.common.zenoh_session import router_config_document
from fleetsight.gateway.auth import check_exposure
from fleetsight.runner import SERVICES
from fleetsight.settings import FleetSightSettings

COMPOSE = yaml.safe_load((REPO / "docker-compose.yml").read_text())
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
DOCKERFILES = sorted((REPO / "deploy").glob("*.Dockerfile"))
K8S = REPO / "deploy" / "k8s"
KUSTOMIZATION = yaml.safe_load((K8S / "kustomization.yaml").read_text())
K8S_DOCS = [
    doc
    for resource in KUSTOMIZATION["resources"]
    for doc in yaml.safe_load_all((K8S / resource).read_text())
]
PINNED_TAG = re.compile(r"^[\w./-]+:\d+\.\d+\.\d+(-[\w.-]+)?$")
"""An exact version tag (x.y.z, maybe a suffix): no latest, no floating 1 or 1.10."""


def pinned(package: str) -> str:
    for requirement in PYPROJECT["project"]["dependencies"]:
        name, _, version = requirement.partition("==")
        if re.sub(r"\[.*\]", "", name) == package:
            return version
    raise AssertionError(f"{package} is not pinned")


def container_config(container: dict) -> tuple[list[str], dict[str, str]]:
    """(command, environment) of a compose service, the environment as a mapping."""
    environment = container.get("environment", {})
    return container["command"], {k: str(v) for k, v in environment.items()}


def mounts(container: dict) -> dict[str, str]:
    """container path -> host path of its bind mounts (named volumes left out)."""
    found = {}
    for volume in container.get("volumes", []):
        host, target = volume.split(":")[:2]
        if host.startswith((".", "/")):
            found[target] = host
    return found


# -- compose --------------------------------------------------------------------------------------


def test_compose_file_validates_against_the_compose_specification():
    schema = json.loads((REPO / "deploy/schemas/compose-spec.json").read_text())
    jsonschema.Draft7Validator(schema).validate(COMPOSE)


def test_every_service_has_a_container_and_the_detector_a_gpu_profile():
    assert set(SERVICES) <= set(COMPOSE["services"])
    gpu = COMPOSE["services"]["detector-gpu"]
    assert gpu["profiles"] == ["gpu"]
    assert gpu["deploy"]["resources"]["reservations"]["devices"][0]["capabilities"] == ["gpu"]
    assert gpu["environment"]["FLEETSIGHT_DETECTOR__MODEL__DEVICE"] == "cuda"
    assert "profiles" not in COMPOSE["services"]["detector"]


def test_every_mounted_file_exists():
    for name, container in COMPOSE["services"].items():
        for target, host in mounts(container).items():
            assert (REPO / host).exists(), f"{name} mounts missing {host} at {target}"


def test_image_tags_are_pinned_and_built_from_dockerfiles_that_exist():
    for name, container in COMPOSE["services"].items():
        assert PINNED_TAG.match(container["image"]), f"{name}: unpinned image {container['image']}"
        if "build" in container:
            assert (REPO / container["build"]["dockerfile"]).is_file()
    version = PYPROJECT["project"]["version"]
    assert COMPOSE["services"]["gateway"]["image"] == f"fleetsight-slim:{version}"
    assert COMPOSE["services"]["detector"]["image"] == f"fleetsight-perception:{version}"


def test_router_is_the_official_image_at_our_zenoh_version():
    router = COMPOSE["services"]["router"]
    assert router["image"] == f"eclipse/zenoh:{pinned('eclipse-zenoh')}"
    (host_config,) = mounts(router).values()
    config = zenoh.Config.from_file(str(REPO / host_config))  # the real parser
    assert '"router"' in config.get_json("mode")


@pytest.mark.parametrize("name", [n for n in COMPOSE["services"] if n != "router"])
def test_containers_run_real_subcommands_in_client_mode_with_a_valid_config(name, monkeypatch):
    container = COMPOSE["services"][name]
    command, environment = container_config(container)
    arguments = build_parser().parse_args(command)  # a real `fleetsight` sub-command
    assert arguments.verb == "run" and arguments.service in name
    host_file = REPO / mounts(container)[arguments.config]
    for variable, value in environment.items():
        monkeypatch.setenv(variable, value)
    settings = load_settings(FleetSightSettings, host_file)
    assert settings.zenoh.mode == "client" and settings.zenoh.connect == ["tcp/router:7447"]
    assert settings.model_dump(exclude={"zenoh", "gateway", "detector"}) == (
        load_settings(FleetSightSettings, REPO / "deploy/fleetsight.yaml").model_dump(
            exclude={"zenoh", "gateway", "detector"}
        )
    ), "the same config as `fleetsight up --config deploy/fleetsight.yaml`"
    if arguments.service == "camera":
        settings.camera(arguments.camera)
    if arguments.service == "gateway":
        assert settings.gateway.host == "0.0.0.0"
        check_exposure(settings.gateway)  # open beyond loopback: said so (allow_anonymous)
        assert container["ports"] == [f"127.0.0.1:{settings.gateway.port}:{settings.gateway.port}"]
    healthcheck = container["healthcheck"]["test"]
    assert build_parser().parse_args(healthcheck[2:]).verb == "healthcheck"


def test_the_example_config_is_the_default_system():
    settings = load_settings(FleetSightSettings, REPO / "deploy" / "fleetsight.yaml")
    assert settings.model_dump() == FleetSightSettings().model_dump()


def test_the_secure_router_file_is_what_the_secure_config_says():
    settings = load_settings(FleetSightSettings, REPO / "deploy" / "fleetsight-secure.yaml")
    document = router_config_document(settings.router.zenoh_settings(settings.zenoh))
    committed = (REPO / "deploy" / "zenoh-router-secure.json5").read_text()
    assert json.loads(committed) == json.loads(document), "run `fleetsight config zenoh-router`"
    zenoh.Config.from_json5(committed)  # and Zenoh's own parser takes it


def test_no_secret_is_committed():
    tracked = subprocess.run(
        ["git", "ls-files", "deploy"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    secrets = [p for p in tracked if p.endswith((".key", ".pem", ".password", "users.txt"))]
    assert secrets == []


# -- images ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dockerfile", DOCKERFILES, ids=lambda p: p.name)
def test_dockerfile_passes_hadolint(dockerfile):
    hadolint = shutil.which("hadolint") or str(REPO / ".venv/bin/hadolint")
    result = subprocess.run([hadolint, str(dockerfile)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("dockerfile", DOCKERFILES, ids=lambda p: p.name)
def test_dockerfile_is_pinned_non_root_with_a_healthcheck(dockerfile):
    text = dockerfile.read_text()
    bases = re.findall(r"^ARG BASE=(\S+)$", text, re.M) + [
        b for b in re.findall(r"^FROM (\S+)", text, re.M) if not b.startswith("$")
    ]
    assert bases and all(PINNED_TAG.match(b) for b in bases), bases
    assert all(b.startswith("python:3.11.") for b in bases)
    assert re.search(r"^USER 10001$", text, re.M) and "useradd" in text
    assert re.search(r'^HEALTHCHECK .*\n?.*CMD \["fleetsight", "healthcheck"', text, re.M)
    for line in re.findall(r"^COPY (.+)$", text, re.M):
        *sources, _destination = shlex.split(line)
        for source in sources:
            assert (REPO / source).exists(), f"{dockerfile.name} copies missing {source}"
    assert 'ENTRYPOINT ["fleetsight"]' in text


def test_the_slim_image_has_what_the_gateway_imports_and_no_perception_stack():
    """Its requirements carry pyproject's pins, and cover every distribution whose module the
    gateway's real startup imports (the probe of test_process_imports)."""
    lines = (REPO / "deploy/requirements-slim.txt").read_text().splitlines()
    requirements = dict(
        line.split("==") for line in lines if line.strip() and not line.startswith("#")
    )
    for name, version in requirements.items():
        assert pinned(re.sub(r"\[.*\]", "", name)) == version
    names = {_norm(re.sub(r"\[.*\]", "", n)) for n in requirements}
    assert not names & {"torch", "opencv-python-headless", "onnxruntime", "scipy", "onnx"}
    config = REPO / "deploy/fleetsight.yaml"
    probe = subprocess.run(
        [".venv/bin/python", "tests/unit/system/import_probe.py", "run", "gateway", str(config)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    modules = json.loads(probe.stdout.splitlines()[-1])["modules"]
    distributions = packages_distributions()
    needed = {_norm(d) for m in modules for d in distributions.get(m.split(".")[0], [])}
    needed -= {"fleetsight", "setuptools", "pip"}  # ours; the base image's
    installed_by = set()
    for name in names:  # what the requirements pull in: their own requirements, transitively
        installed_by |= _closure(name)
    assert needed <= installed_by, f"the slim image lacks {sorted(needed - installed_by)}"


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _closure(name: str, seen: set[str] | None = None) -> set[str]:
    from importlib.metadata import PackageNotFoundError, requires

    seen = seen if seen is not None else set()
    key = _norm(name)
    if key in seen:
        return seen
    seen.add(key)
    try:
        for requirement in requires(key) or []:
            if "extra ==" in requirement and "standard" not in requirement:
                continue
            _closure(re.split(r"[ ;<>=!~\[(]", requirement, maxsplit=1)[0], seen)
    except PackageNotFoundError:
        pass
    return seen


def test_dockerignore_keeps_the_context_small_and_secrets_out():
    ignored = (REPO / ".dockerignore").read_text().split()
    for entry in (".git", ".venv", "tests", "deploy/certs/test", "deploy/certs/*.key"):
        assert entry in ignored


# -- kubernetes -----------------------------------------------------------------------------------


def test_kubernetes_manifests_validate_against_the_api_schemas():
    import kubernetes_validate

    for doc in K8S_DOCS:
        kubernetes_validate.validate(doc, "1.37.0", strict=True)


def test_kustomization_names_files_that_exist_and_copies_kept_identical():
    for resource in KUSTOMIZATION["resources"]:
        assert (K8S / resource).is_file()
    generated = {}
    for generator in KUSTOMIZATION["configMapGenerator"]:
        for file in generator["files"]:
            assert (K8S / file).read_text() == (REPO / "deploy" / file).read_text(), file
        generated[generator["name"]] = generator["files"]
    for doc in K8S_DOCS:
        if doc["kind"] != "Deployment":
            continue
        for volume in doc["spec"]["template"]["spec"]["volumes"]:
            if "configMap" in volume and not volume["configMap"].get("optional"):
                assert volume["configMap"]["name"] in generated


def _containers():
    for doc in K8S_DOCS:
        if doc["kind"] == "Deployment":
            yield from doc["spec"]["template"]["spec"]["containers"]


def test_kubernetes_containers_use_our_images_commands_and_config_keys(monkeypatch):
    built = {c["image"] for c in COMPOSE["services"].values()}
    services = set()
    for container in _containers():
        assert container["image"] in built, container["image"]
        if container["name"] == "router":
            continue
        arguments = build_parser().parse_args(container["args"])
        services.add(arguments.service)
        assert arguments.config == "/etc/fleetsight/fleetsight.yaml"
        env = {e["name"]: e["value"] for e in container["env"]}
        for variable, value in env.items():
            monkeypatch.setenv(variable, value)
        settings = load_settings(FleetSightSettings, K8S / "fleetsight.yaml")  # keys exist
        assert settings.zenoh.connect == ["tcp/fleetsight-router:7447"]
        for variable in env:
            monkeypatch.delenv(variable)
        probe = container["livenessProbe"]["exec"]["command"]
        assert build_parser().parse_args(probe[1:]).verb == "healthcheck"
    assert services == set(SERVICES) - {"router"}
    routers = [d for d in K8S_DOCS if d["kind"] == "Service"]
    assert {"fleetsight-router", "fleetsight-gateway"} == {d["metadata"]["name"] for d in routers}
