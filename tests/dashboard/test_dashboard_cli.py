"""``gctl view`` / ``gctl dashboard``: bad input is one line and exit 2; beyond loopback the
pages need the printed token (no browser needed to see the refusals; on loopback they are open:
the browser test opens them without one)."""

from __future__ import annotations

import http.cookiejar
import re
import subprocess
import sys
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from gctl.cli import main

pytest.importorskip("bokeh", reason="the dashboard extra (pip install 'gctl[dashboard]')")

LOG = Path(__file__).resolve().parents[1] / "data" / "logs" / "run-start-v2.mcap"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["view", "nosuch.mcap"], "no such log file: nosuch.mcap"),
        (["view", str(LOG), "--http", "localhost"], "invalid HTTP address 'localhost'"),
        (["dashboard", "--connect", "tcp/127.0.0.1"], "invalid endpoint"),
        (["dashboard", "--logs", "nosuchdir"], "--logs nosuchdir: no such directory"),
        (["dashboard", "--logs", str(LOG.parent)], "no campaign running in the catalog of"),
        (["campaign", "run", "--dashboard", "nohost:99999"], "invalid HTTP address"),
    ],
)
def test_bad_input_is_one_line(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *_args: object, **_kw: object) -> None:
        return None


def test_beyond_loopback_the_pages_need_the_token() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "gctl", "view", str(LOG), "--http", "0.0.0.0:0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        m = re.match(r"gctl-dashboard ready http://0\.0\.0\.0:(\d+)/\?token=(\S+)", line)
        assert m, line
        base, token = f"http://127.0.0.1:{m.group(1)}", m.group(2)
        jar = http.cookiejar.CookieJar()
        opener = urllib.request.build_opener(_NoRedirect, urllib.request.HTTPCookieProcessor(jar))

        def status(url: str, data: bytes | None = None) -> int:
            try:
                return opener.open(url, data=data, timeout=30).status
            except urllib.error.HTTPError as exc:
                return exc.code

        assert status(base + "/") == 302  # to the login page
        assert status(base + "/?token=wrong") == 302
        assert status(base + "/login", urllib.parse.urlencode({"token": "no"}).encode()) == 403
        assert not list(jar)
        assert status(base + "/login", urllib.parse.urlencode({"token": token}).encode()) == 302
        assert status(base + "/") == 200  # the signed cookie
        jar.clear()
        assert status(base + f"/?token={token}") == 200
    finally:
        proc.terminate()
        proc.wait(timeout=30)
