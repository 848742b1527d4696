"""``robust-ts paper --html FILE --view``."""

from __future__ import annotations

from robust_ts import cli
from robust_ts.viz import meshcat as rmc


def test_paper_writes_html_and_views(tmp_path, capsys, monkeypatch):
    played = {}
    real_play = rmc.TrackingViewer.play

    def play(self, result, speed=1.0, **kw):
        played["url"], played["speed"], played["n"] = self.url, speed, len(result.t)
        return real_play(self, result, speed=50.0, **kw)  # keep the test short

    monkeypatch.setattr(rmc.TrackingViewer, "play", play)
    page = tmp_path / "view" / "paper.html"
    code = cli.main(["paper", "--out", str(tmp_path / "out"), "--duration", "0.5", "--html", str(page), "--view"])
    out = capsys.readouterr().out
    assert code == 0
    assert page.is_file() and rmc.external_urls(page.read_text()) == []
    assert "Meshcat viewer at http://127.0.0.1:" in out
    assert played["url"].startswith("http://127.0.0.1:") and played["speed"] == 1.0 and played["n"] > 10


def test_paper_parser_has_the_viewer_options():
    args = cli.build_parser().parse_args(["paper", "--html", "x.html", "--view", "--duration", "2"])
    assert args.html == "x.html" and args.view is True and args.duration == 2.0
    args = cli.build_parser().parse_args(["paper"])
    assert args.html is None and args.view is False and args.duration is None
