"""docker-compose.yml and the Dockerfile, checked statically (no Docker engine here)."""

import re
import shlex
import tomllib

import pytest
import yaml
import zenoh
from support import REPO

from fleetsight.common.settings import load_settings
from fleetsight.gateway.auth import check_exposure
from fleetsight.runner import SERVICES
from fleetsight.settings import FleetSightSettings

COMPOSE = yaml.safe_load((REPO / "docker-compose.yml").read_text())
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
DOCKERFILE = (REPO / "deploy" / "Dockerfile").read_text()


def pinned(package: str) -> str:
    for requirement in PYPROJECT["project"]["dependencies"]:
        name, _, version = requirement.partition("==")
        if re.sub(r"\[.*\]", "", name) == package:
            return version
    raise AssertionError(f"{package} is not pinned")


def test_every_service_has_a_container():
    assert set(COMPOSE["services"]) == set(SERVICES)


def test_router_is_the_official_image_at_our_zenoh_version():
    router = COMPOSE["services"]["router"]
    assert router["image"] == f"eclipse/zenoh:{pinned('eclipse-zenoh')}"
    host_config = router["volumes"][0].split(":")[0]
    config = zenoh.Config.from_file(str(REPO / host_config))  # the real parser
    assert '"router"' in config.get_json("mode")


@pytest.mark.parametrize("service", [s for s in SERVICES if s != "router"])
def test_service_containers_run_their_service_with_a_valid_config(service, monkeypatch):
    container = COMPOSE["services"][service]
    command = container["command"]
    assert command[:2] == ["run", service]
    config_in_container = command[command.index("--config") + 1]
    mounts = dict(v.rsplit(":", 2)[:2][::-1] for v in container["volumes"])
    host_file = REPO / mounts[config_in_container]
    for name, value in container["environment"].items():
        monkeypatch.setenv(name, str(value))
    settings = load_settings(FleetSightSettings, host_file)
    assert settings.zenoh.connect == ["tcp/router:7447"]
    if service == "gateway":
        assert settings.gateway.host == "0.0.0.0"
        check_exposure(settings.gateway)  # open beyond loopback: said so (allow_anonymous)
        assert container["ports"] == [f"127.0.0.1:{settings.gateway.port}:{settings.gateway.port}"]
    if service == "camera":
        settings.camera(command[command.index("--camera") + 1])


def test_dockerfile_builds_from_what_exists():
    assert re.search(r"^FROM python:3\.11", DOCKERFILE, re.M)
    assert PYPROJECT["project"]["requires-python"].startswith(">=3.11")
    for line in re.findall(r"^COPY (.+)$", DOCKERFILE, re.M):
        *sources, _destination = shlex.split(line)
        for source in sources:
            assert (REPO / source).exists(), f"Dockerfile copies missing {source}"
    assert 'ENTRYPOINT ["fleetsight"]' in DOCKERFILE


def test_the_example_config_is_the_default_system():
    settings = load_settings(FleetSightSettings, REPO / "deploy" / "fleetsight.yaml")
    assert settings.model_dump() == FleetSightSettings().model_dump()
