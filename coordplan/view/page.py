"""The page: one self-contained HTML file (three.js, the viewer and the scene inlined).

``page_html(scene, frames)`` fills page.html with the scene's JSON, the vendored three.js
(vendor/three.min.js, npm three@0.187.0 bundled with OrbitControls; vendor/README.md) and
viewer.js. Nothing in the page names another file or a network address, so it opens from disk
offline (tested in headless Chromium with the network off).
"""

from __future__ import annotations

import functools
import html
import json
import re
from importlib import resources
from typing import Any

#: The vendored three.js (vendor/README.md says how it was made).
VENDOR_VERSION = "three.js r187 (npm three@0.187.0, MIT)"
_PLACEHOLDER = re.compile(r"__(VERSION|THREE_VERSION|TITLE|SUBTITLE|ABOUT|SCENE|THREEJS|VIEWER)__")


@functools.cache
def _asset(name: str) -> str:
    return resources.files("coordplan.view").joinpath(name).read_text(encoding="utf-8")


def script_json(data: Any) -> str:
    """JSON safe inside a <script> element ("</" and "<!--" cannot end or open anything there)."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def page_html(scene: dict[str, Any], subtitle: str, about: str, version: str) -> str:
    """The page's text for a scene (build_scene's data with its packed frames under "frames")."""
    values = {
        "VERSION": html.escape(version), "THREE_VERSION": html.escape(VENDOR_VERSION),
        "TITLE": html.escape(str(scene["name"])), "SUBTITLE": html.escape(subtitle), "ABOUT": html.escape(about),
        "SCENE": script_json(scene), "THREEJS": _asset("vendor/three.min.js"), "VIEWER": _asset("viewer.js"),
    }
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], _asset("page.html"))
