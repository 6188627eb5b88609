"""The lane colours told apart by colour-blind students: the palette is read from ``web/catalog.js`` (and the
stylesheet's copies of it), each colour is seen as a protanope, a deuteranope and a tritanope would see it (Machado,
Oliveira and Fernandes 2009, severity 1, applied to linear sRGB), and every pair of lanes must still differ by a
CIEDE2000 of at least ``MIN_LANES``. The colour is not the only cue: each lane has a marker of its own. No browser."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest

WEB = Path(__file__).resolve().parents[2] / "web"

MIN_LANES = 20.0  # CIEDE2000 between two lanes (and a lane the catalogue does not know), in every vision
MIN_REFERENCE = 15.0  # between a lane and the reference line q_ref (drawn dashed besides)

# Machado et al. 2009, "A physiologically-based model for simulation of color vision deficiency", severity 1.0
MACHADO = {
    "protanopia": [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216], [-0.003882, -0.048116, 1.051998]],
    "deuteranopia": [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.011820, 0.042940, 0.968881]],
    "tritanopia": [[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602], [0.004733, 0.691367, 0.303900]],
}
VISIONS = {"normal": np.eye(3), **{k: np.array(m) for k, m in MACHADO.items()}}
SRGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                        [0.0193339, 0.1191920, 0.9503041]])
WHITE_D65 = SRGB_TO_XYZ @ np.ones(3)


def linear(hex_color: str) -> np.ndarray:
    """#rrggbb as linear-light sRGB in [0, 1]."""
    c = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)]) / 255.0
    out: np.ndarray = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return out


def lab(rgb_linear: np.ndarray) -> tuple[float, float, float]:
    """CIELAB (D65) of a linear sRGB colour."""
    xyz = SRGB_TO_XYZ @ rgb_linear / WHITE_D65
    d = 6 / 29
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d**2) + 4 / 29)
    return float(116 * f[1] - 16), float(500 * (f[0] - f[1])), float(200 * (f[1] - f[2]))


def seen(hex_color: str, vision: str) -> tuple[float, float, float]:
    """The colour in CIELAB as a viewer with that vision sees it (out-of-gamut results clipped)."""
    return lab(np.clip(VISIONS[vision] @ linear(hex_color), 0.0, 1.0))


def ciede2000(lab1: tuple[float, float, float], lab2: tuple[float, float, float]) -> float:
    """CIEDE2000 colour difference (Sharma, Wu and Dalal 2005), kL = kC = kH = 1."""
    (l1, a1, b1), (l2, a2, b2) = lab1, lab2
    c_bar = (np.hypot(a1, b1) + np.hypot(a2, b2)) / 2
    g = 0.5 * (1 - np.sqrt(c_bar**7 / (c_bar**7 + 25.0**7)))
    a1p, a2p = (1 + g) * a1, (1 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p, h2p = np.degrees(np.arctan2(b1, a1p)) % 360, np.degrees(np.arctan2(b2, a2p)) % 360
    dh = 0.0 if c1p * c2p == 0 else (h2p - h1p + 180) % 360 - 180
    d_l, d_c = l2 - l1, c2p - c1p
    d_h = 2 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh) / 2)
    l_bar, cp_bar = (l1 + l2) / 2, (c1p + c2p) / 2
    if c1p * c2p == 0:
        h_bar = h1p + h2p
    elif abs(h1p - h2p) <= 180:
        h_bar = (h1p + h2p) / 2
    else:
        h_bar = (h1p + h2p + (360 if h1p + h2p < 360 else -360)) / 2
    t = (1 - 0.17 * np.cos(np.radians(h_bar - 30)) + 0.24 * np.cos(np.radians(2 * h_bar))
         + 0.32 * np.cos(np.radians(3 * h_bar + 6)) - 0.20 * np.cos(np.radians(4 * h_bar - 63)))
    d_theta = 30 * np.exp(-(((h_bar - 275) / 25) ** 2))
    r_c = 2 * np.sqrt(cp_bar**7 / (cp_bar**7 + 25.0**7))
    s_l = 1 + 0.015 * (l_bar - 50) ** 2 / np.sqrt(20 + (l_bar - 50) ** 2)
    s_c = 1 + 0.045 * cp_bar
    s_h = 1 + 0.015 * cp_bar * t
    r_t = -np.sin(np.radians(2 * d_theta)) * r_c
    return float(np.sqrt((d_l / s_l) ** 2 + (d_c / s_c) ** 2 + (d_h / s_h) ** 2 + r_t * (d_c / s_c) * (d_h / s_h)))


def js_object(source: str, name: str) -> dict[str, str]:
    """``export const NAME = { key: 'value', ... };`` of a JS module, as a dict."""
    match = re.search(rf"export const {name} = \{{([^}}]*)\}}", source)
    assert match, f"{name} not found"
    return dict(re.findall(r"(\w+): '([^']*)'", match.group(1)))


def js_string(source: str, name: str) -> str:
    match = re.search(rf"const {name} = '([^']*)'", source)
    assert match, f"{name} not found"
    return match.group(1)


CATALOG = (WEB / "catalog.js").read_text()
LANES = js_object(CATALOG, "LANE_COLORS")
FALLBACK = js_string(CATALOG, "FALLBACK_COLOR")
REFERENCE = js_string((WEB / "charts.js").read_text(), "REF_COLOR")


@pytest.mark.parametrize(("lab1", "lab2", "expected"), [
    # Sharma, Wu and Dalal 2005, table 1: pairs 1, 7, 17 and 18
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((50.0, 2.5, 0.0), (61.0, -5.0, 29.0), 22.8977),
])
def test_ciede2000_gives_the_published_differences(lab1: tuple[float, float, float], lab2: tuple[float, float, float],
                                                   expected: float) -> None:
    assert ciede2000(lab1, lab2) == pytest.approx(expected, abs=1e-4)
    assert ciede2000(lab2, lab1) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("vision", list(MACHADO))
def test_the_simulated_visions_keep_greys_grey_and_merge_what_they_should(vision: str) -> None:
    grey = linear("#808080")
    assert VISIONS[vision] @ grey == pytest.approx(grey, abs=1e-5)
    # the textbook confusions: red and green for the red-green visions, blue and green for tritanopia
    pair = ("#2ca02c", "#ff7f0e") if vision != "tritanopia" else ("#1f77b4", "#2ca02c")
    assert ciede2000(seen(pair[0], vision), seen(pair[1], vision)) < ciede2000(seen(pair[0], "normal"),
                                                                                 seen(pair[1], "normal")) / 2


@pytest.mark.parametrize("vision", list(VISIONS))
def test_every_pair_of_lanes_differs_in_every_vision(vision: str) -> None:
    colors = {**LANES, "a lane the catalogue does not know": FALLBACK}
    close = {(a, b): round(d, 1) for a, b in itertools.combinations(colors, 2)
             if (d := ciede2000(seen(colors[a], vision), seen(colors[b], vision))) < MIN_LANES}
    assert close == {}, f"lanes too alike for {vision} (CIEDE2000 < {MIN_LANES})"
    near_reference = {lane: round(d, 1) for lane, color in LANES.items()
                      if (d := ciede2000(seen(color, vision), seen(REFERENCE, vision))) < MIN_REFERENCE}
    assert near_reference == {}, f"lanes too like the reference line for {vision}"


def test_the_stylesheet_and_the_catalogue_agree_on_the_lane_colours() -> None:
    css = dict(re.findall(r"--(\w+): (#[0-9a-f]{6});", (WEB / "style.css").read_text()))
    assert {lane: css[lane] for lane in LANES} == LANES


def test_every_lane_has_a_marker_of_its_own_besides_its_colour() -> None:
    markers = js_object(CATALOG, "LANE_MARKERS")
    fallback = js_string(CATALOG, "FALLBACK_MARKER")
    assert set(markers) == set(LANES)
    assert len({*markers.values(), fallback}) == len(LANES) + 1
    # each is drawn on the charts and shaped in the legend
    charts, css = (WEB / "charts.js").read_text(), (WEB / "style.css").read_text()
    for marker in {*markers.values(), fallback}:
        assert f"marker === '{marker}'" in charts or marker == "diamond", marker  # the diamond is the last branch
        assert f".marker-{marker} .u-marker" in css or marker == "square", marker  # uPlot's marker is a square


def relative_luminance(hex_color: str) -> float:
    return float((SRGB_TO_XYZ @ linear(hex_color))[1])


def test_the_lane_text_colours_meet_wcag_aa_on_the_page() -> None:
    text = js_object(CATALOG, "LANE_TEXT_COLORS")
    assert set(text) == set(LANES)
    for background in ("#ffffff", "#f2f4f7"):
        for lane, color in text.items():
            ratio = (relative_luminance(background) + 0.05) / (relative_luminance(color) + 0.05)
            assert ratio >= 4.5, (lane, color, background, ratio)


def test_the_rerun_recordings_use_the_same_lane_colours() -> None:
    from server.recording.blueprint import LANE_COLORS

    assert LANE_COLORS == LANES
