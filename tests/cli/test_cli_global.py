"""Options of the gctl command itself: --version, --verbose / --quiet."""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest

from gctl import __version__
from gctl.cli import main


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.startswith(f"gctl {__version__}")


@pytest.mark.parametrize(("flag", "level"), [("-v", logging.INFO), ("-q", logging.ERROR)])
def test_verbose_and_quiet_set_the_log_level(flag: str, level: int) -> None:
    code = (
        "import logging, sys\n"
        "from gctl.cli import main\n"
        f"main([{flag!r}, 'campaign', 'default-plan'])\n"
        "print(logging.getLogger().level, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == str(level)
    assert "FCCF" in done.stdout
