"""/docs and /redoc work without internet: their pages name no outside URL and every asset they
load comes from the gateway (issue 19: Swagger UI came from a CDN, blank on a lab network)."""

import re

import pytest
from fastapi.testclient import TestClient

from fleetsight.gateway.app import create_app
from fleetsight.settings import FleetSightSettings

ASSET = re.compile(r"""(?:src|href)=["']([^"']+)["']""")


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app(FleetSightSettings())) as client:
        yield client


@pytest.mark.parametrize(
    "page, expected_assets, marker",
    [
        ("/docs", 3, b"SwaggerUIBundle"),  # bundle js, css, favicon
        ("/redoc", 2, b"Redoc"),  # standalone js, favicon
    ],
)
def test_the_docs_pages_load_only_from_the_gateway(client, page, expected_assets, marker):
    response = client.get(page)
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/html")
    assert re.findall(r"https?://", response.text) == [], "the page names an outside URL"
    assets = ASSET.findall(response.text)
    assert len(assets) == expected_assets and all(a.startswith("/docs-assets/") for a in assets)
    scripts = []
    for asset in assets:
        served = client.get(asset)
        assert served.status_code == 200 and len(served.content) > 1000, asset
        if asset.endswith(".js"):
            scripts.append(served.content)
    assert any(marker in script for script in scripts)


def test_swagger_ui_asks_no_outside_validator(client):
    # Swagger UI's default fetches a badge from validator.swagger.io.
    assert '"validatorUrl": null' in client.get("/docs").text


def test_the_oauth2_redirect_page_and_the_schema_are_served(client):
    assert client.get("/docs/oauth2-redirect").status_code == 200
    assert client.get("/openapi.json").json()["info"]["title"] == "FleetSight gateway"
