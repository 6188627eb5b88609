"""The dashboard's files come from the setting web_dir (PM1R_WEB_DIR), so an installed package serves them too."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.config import Settings
from server.web import UPLOT, dashboard_missing

ClientWith = Callable[..., AbstractContextManager[TestClient]]

REPO = Path(__file__).resolve().parents[2]


def _web_dir(root: Path, uplot: bool = True) -> Path:
    web = root / "elsewhere" / "web"
    web.mkdir(parents=True)
    (web / "index.html").write_text("<!doctype html><title>pm1r here</title>")
    if uplot:
        (web / UPLOT).mkdir(parents=True)
        (web / UPLOT / "uPlot.esm.js").write_text("export default 42;")
    return web


def test_the_default_is_the_source_checkout(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("PM1R_WEB_DIR", raising=False)
    assert Settings().web_dir == REPO / "web"
    monkeypatch.setenv("PM1R_WEB_DIR", "/srv/pm1r/web")
    assert Settings().web_dir == Path("/srv/pm1r/web")


def test_serves_the_configured_directory(tmp_path: Path, client_with: ClientWith) -> None:
    web = _web_dir(tmp_path)
    with client_with(web_dir=web) as client:
        page = client.get("/")
        assert page.status_code == 200 and "pm1r here" in page.text
        vendor = client.get("/vendor/uplot/uPlot.esm.js")
        assert vendor.status_code == 200 and vendor.text == "export default 42;"
        assert client.get("/api/health").status_code == 200
        assert client.get("/api/nothing").json() == {"detail": "Not Found"}
    assert dashboard_missing(web) is None


def test_a_missing_directory_is_a_404_not_a_500(tmp_path: Path, client_with: ClientWith) -> None:
    web = _web_dir(tmp_path, uplot=False)
    gone = tmp_path / "no" / "such" / "web"
    with client_with(web_dir=web) as client:
        assert client.get("/").status_code == 200
        assert client.get("/vendor/uplot/uPlot.esm.js").status_code == 404
    with client_with(web_dir=gone) as client:
        assert client.get("/").status_code == 404
        assert client.get("/index.html").status_code == 404
        assert client.get("/api/health").status_code == 200
    assert "npm ci" in (dashboard_missing(web) or "")
    message = dashboard_missing(gone) or ""
    assert str(gone) in message and "PM1R_WEB_DIR" in message


def test_an_empty_token_means_no_token(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PM1R_API_TOKEN", "")
    assert Settings().teacher_token is None
    monkeypatch.setenv("PM1R_API_TOKEN", "s3cret")
    token = Settings().teacher_token
    assert token is not None and token.get_secret_value() == "s3cret"
