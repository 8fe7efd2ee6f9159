"""shown_path: relative under the base directory, as given elsewhere."""
import os

from ctramp_common.paths import shown_path


def test_relative_under_the_base_and_unchanged_outside(tmp_path, monkeypatch):
    inside = tmp_path / "repo" / "models"
    inside.mkdir(parents=True)
    assert shown_path(inside, tmp_path / "repo") == "models"
    assert shown_path(str(inside), tmp_path / "repo") == "models"
    assert shown_path("/elsewhere/data", tmp_path / "repo") == "/elsewhere/data"
    monkeypatch.chdir(tmp_path)
    assert shown_path(inside) == os.path.join("repo", "models")   # default base: the working directory
