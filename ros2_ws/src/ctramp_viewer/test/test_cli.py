"""ctramp-viewer's command line: argument checks and configuration errors (exit code 2)."""
from __future__ import annotations

from pathlib import Path

import pytest

from ctramp_viewer import cli


def test_argument_checks() -> None:
    args = cli.parse_args([])
    assert args.port == 8080 and args.host == "127.0.0.1" and not args.retrieval
    for bad in (["--port", "70000"], ["--update-rate", "0"], ["--retrieval"], ["--k", "0", "--data", "x"]):
        with pytest.raises(SystemExit):
            cli.parse_args(bad)


def test_retrieval_configuration_errors_exit_2(tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    models = Path(__file__).resolve().parents[4] / "models"
    assert cli.main(["--retrieval", "--data", str(empty), "--model-dir", str(models), "--port", "0"]) == 2
    assert "ctramp-viewer-pool --out" in capsys.readouterr().err
    assert cli.main(["--retrieval", "--data", str(empty), "--model-dir", str(tmp_path / "none"), "--port", "0"]) == 2
    assert "not found" in capsys.readouterr().err
