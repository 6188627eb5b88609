"""GET /api/presets and /api/presets/{name}."""

from __future__ import annotations

from fastapi.testclient import TestClient

import sim_core


def test_list_presets_with_descriptions(client: TestClient) -> None:
    data = client.get("/api/presets").json()
    names = [p["name"] for p in data]
    assert names == list(sim_core.PRESETS)
    assert {"C1", "C2", "C3"} <= set(names)
    c2 = next(p for p in data if p["name"] == "C2")
    assert "C2" in c2["description"] and c2["lanes"] == ["adrc", "mfc"] and c2["duration"] == 10.0
    assert [p["name"] for p in data if p["default"]] == [sim_core.DEFAULT_PRESET]


def test_get_preset_is_the_full_scenario(client: TestClient) -> None:
    data = client.get("/api/presets/C3").json()
    assert data == sim_core.preset("C3").to_data()


def test_unknown_preset_is_404_naming_what_exists(client: TestClient) -> None:
    r = client.get("/api/presets/C9")
    assert r.status_code == 404
    assert "C9" in r.json()["detail"] and "C1" in r.json()["detail"]
