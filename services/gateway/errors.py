"""JSON errors for HTTP clients: every 4xx says what was wrong and where."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException


class BadParameter(Exception):
    """A query parameter that parsed but makes no sense (e.g. an id list with a word in it)."""

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(message)
        self.parameter = parameter
        self.message = message


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid_request(_request: Request, error: RequestValidationError) -> JSONResponse:
        problems = [
            {
                "parameter": ".".join(str(p) for p in e["loc"][1:]) or str(e["loc"][0]),
                "in": str(e["loc"][0]),
                "message": e["msg"],
            }
            for e in error.errors()
        ]
        summary = "; ".join(f"{p['parameter']}: {p['message']}" for p in problems)
        return JSONResponse(
            status_code=422,
            content={"error": "invalid_parameter", "message": summary, "problems": problems},
        )

    @app.exception_handler(BadParameter)
    async def _bad_parameter(_request: Request, error: BadParameter) -> JSONResponse:
        return JSONResponse(
            status_code=400,
            content={
                "error": "invalid_parameter",
                "message": f"{error.parameter}: {error.message}",
                "problems": [
                    {"parameter": error.parameter, "in": "query", "message": error.message}
                ],
            },
        )

    @app.exception_handler(HTTPException)
    async def _http_error(_request: Request, error: HTTPException) -> JSONResponse:
        return JSONResponse(
            status_code=error.status_code,
            content={
                "error": "not_found" if error.status_code == 404 else "http_error",
                "message": str(error.detail),
            },
        )
