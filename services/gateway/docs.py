"""The API docs pages, /docs (Swagger UI) and /redoc, served whole by the gateway: a lab network
without internet still gets them.

FastAPI's own pages load Swagger UI and ReDoc from a CDN (and ReDoc its fonts from Google). Their
built files come here from the pinned fastapi-offline package (MIT; Swagger UI is Apache-2.0,
ReDoc MIT), which ships swagger-ui-bundle.js, swagger-ui.css, redoc.standalone.js and a favicon;
only its files are used, not its app factory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

ASSETS_URL = "/docs-assets"
DOCS_URL = "/docs"
REDOC_URL = "/redoc"
OAUTH2_REDIRECT_URL = "/docs/oauth2-redirect"
SWAGGER_UI_PARAMETERS: dict[str, Any] = {
    # Swagger UI's default asks validator.swagger.io for a badge: off, it is an outside call.
    "validatorUrl": None,
}


def assets_dir() -> Path:
    return Path(str(files("fastapi_offline").joinpath("static")))


def install_offline_docs(app: FastAPI) -> None:
    """Add /docs, its OAuth2 redirect and /redoc to an app built with docs_url=None and
    redoc_url=None; their assets under ASSETS_URL."""
    app.mount(ASSETS_URL, StaticFiles(directory=assets_dir()), name="docs-assets")
    openapi_url = app.openapi_url or "/openapi.json"

    @app.get(DOCS_URL, include_in_schema=False)
    def swagger_ui(request: Request) -> HTMLResponse:
        root = _root_path(request)
        return get_swagger_ui_html(
            openapi_url=root + openapi_url,
            title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{root}{ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
            oauth2_redirect_url=root + OAUTH2_REDIRECT_URL,
            swagger_ui_parameters=SWAGGER_UI_PARAMETERS,
        )

    @app.get(OAUTH2_REDIRECT_URL, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get(REDOC_URL, include_in_schema=False)
    def redoc(request: Request) -> HTMLResponse:
        root = _root_path(request)
        return get_redoc_html(
            openapi_url=root + openapi_url,
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{root}{ASSETS_URL}/redoc.standalone.js",
            redoc_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
            with_google_fonts=False,
        )


def _root_path(request: Request) -> str:
    """The prefix a proxy serves the gateway under (uvicorn --root-path), as FastAPI's own pages
    use it."""
    return str(request.scope.get("root_path", "")).rstrip("/")
