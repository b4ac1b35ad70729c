import frarl


def test_library_api_is_reachable_from_the_package():
    from frarl.car_following.evaluation import evaluate
    from frarl.training import train

    assert frarl.train is train
    assert frarl.evaluate is evaluate
    assert sorted(frarl.__all__) == frarl.__all__


def test_every_data_file_of_frarl_is_package_data():
    """Issue 25 item 9: the wheel ships frarl's non-code files (pendulum.{yaml,mtl})."""
    import fnmatch
    from pathlib import Path

    import pytest

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    root = Path(frarl.__file__).parent
    config = tomllib.loads((root.parent / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns = config["package-data"]["frarl"]
    data = [
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts
    ]
    assert "examples/pendulum.yaml" in data
    assert "examples/pendulum.mtl" in data
    assert [f for f in data if not any(fnmatch.fnmatch(f, pat) for pat in patterns)] == []
    assert config["include-package-data"] is False  # no "Package would be ignored" warnings
