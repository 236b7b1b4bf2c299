"""The page's packed plotly.js (spherectl.simulation.replay.plotly_script): cached by plotly.js's SHA-256."""

import base64
import gzip

from spherectl.simulation import replay


def test_packed_plotly_js_is_cached_and_equal_to_packing_it(tmp_path, monkeypatch):
    monkeypatch.setenv("SPHERECTL_CACHE", str(tmp_path))
    js = replay.plotly_js().encode("utf-8")
    packed = replay._packed_plotly_js()
    assert gzip.decompress(base64.b64decode(packed)) == js  # the page unpacks plotly.js itself
    assert packed == base64.b64encode(gzip.compress(js, compresslevel=9, mtime=0)).decode("ascii")
    (cached,) = tmp_path.glob("plotly_*.js.gz.b64")
    assert cached.read_text(encoding="ascii") == packed
    cached.write_text("read from the cache", encoding="ascii")  # a second page reads the file, not plotly.js
    assert replay._packed_plotly_js() == "read from the cache"
    assert "read from the cache" in replay.plotly_script()


def test_packed_plotly_js_without_a_writable_cache(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("SPHERECTL_CACHE", str(blocked / "cache"))  # under a file: cannot be made
    js = replay.plotly_js().encode("utf-8")
    assert gzip.decompress(base64.b64decode(replay._packed_plotly_js())) == js
