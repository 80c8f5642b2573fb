"""--config FILE.toml: options from a file, the command line winning, unknown keys refused."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from vfsensor.cli import main

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("config") / "push.csv"
    assert main(["simulate", "push-link4", "--out", str(out), "--duration", "0.6"]) == 0
    return out


def test_options_come_from_the_file_and_the_command_line_wins(log: Path, tmp_path: Path) -> None:
    config = tmp_path / "run.toml"
    config.write_text('robot = "LWR4"\ngain = "200"\nno-dq = true\n[estimate]\ncontact = ["4:0.0,0.0,0.5"]\n'
                      'residual-std = "0.05"\n')
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    assert main(["--config", str(config), "estimate", str(log), "--out", str(a)]) == 0
    assert main(["estimate", str(log), "--robot", "lwr4", "--gain", "200", "--no-dq", "--contact", "4:0.0,0.0,0.5",
                 "--residual-std", "0.05", "--out", str(b)]) == 0
    assert "f1_x_std" in a.read_text().splitlines()[0]
    assert a.read_bytes() == b.read_bytes()
    assert main(["estimate", str(log), "--robot", "lwr4",
                 "--config", str(config), "--gain", "20", "--out", str(c)]) == 0
    assert c.read_bytes() != a.read_bytes()  # --gain on the command line wins


@pytest.mark.parametrize(("text", "message"), [
    ('gian = "100"\n', "unknown keys gian"),
    ('[estimat]\ngain = "1"\n', "unknown keys [estimat]"),
    ('[estimate]\nlink = "4"\n', "unknown keys [estimate] link"),
    ('gain = [1, 2]\n', "gain takes one value"),
    ('no-dq = "yes"\n', "no-dq is a flag"),
    ('gain = \n', "not a valid TOML file"),
    ('threshold = "abc"\n', "bad.toml: threshold = 'abc' is not a valid value"),
    ('[estimate]\nmethod = "foo"\n', "bad.toml: method = 'foo' is not one of map, damped"),
])
def test_bad_files_are_one_line_errors(log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       text: str, message: str) -> None:
    config = tmp_path / "bad.toml"
    config.write_text(text)
    assert main(["--config", str(config), "estimate", str(log), "--out", str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_print_defaults_is_a_complete_valid_file(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                 log: Path) -> None:
    assert main(["config", "--print-defaults"]) == 0
    text = capsys.readouterr().out
    assert "[estimate]" in text and "# gain = \"50\"" in text and "# tare = 0.0" in text
    # uncommenting the defaults of a command gives a file that configures it
    section = text.split("[residual]\n")[1].split("\n[")[0]
    body = "\n".join(line[2:] for line in section.splitlines()
                     if re.match(r"# [a-z][a-z-]* = .", line))
    data = tomllib.loads("[residual]\n" + body)
    assert "gain" in data["residual"]
    config = tmp_path / "defaults.toml"
    config.write_text('robot = "lwr4"\n[residual]\n' + body)  # the one option without a default
    assert main(["--config", str(config), "residual", str(log), "--out", str(tmp_path / "r.csv")]) == 0
