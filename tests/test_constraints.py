"""The environment is the one constraints.txt pins (what setup.sh, CI and the image install)."""

import importlib.util
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("constraints_tool",
                                                  ROOT / "scripts" / "constraints.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_installed_versions_match_constraints() -> None:
    problems = _tool().differences()
    assert not problems, ("the environment differs from constraints.txt (re-run "
                          "scripts/setup.sh, or refresh: docs/deploy.md#pinned-versions):\n"
                          + "\n".join(problems))


def test_every_project_requirement_is_pinned_compatibly() -> None:
    tool = _tool()
    pins = tool.read_pins()
    for req, _extra in tool.root_requirements():
        name = tool.canonicalize_name(req.name)
        assert name in pins, f"{req} of pyproject.toml is not in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject's {req}"


def test_pinned_mpe2_has_the_benchmark_anchor() -> None:
    """apps/bench.py flies mpe2's simple_spread_v4 (1.2.0 dropped v3)."""
    assert "mpe2" in _tool().read_pins()
    files = {str(f) for f in metadata.files("mpe2") or []}
    assert "mpe2/simple_spread_v4.py" in files, f"mpe2 {metadata.version('mpe2')}"


def test_pins_file_refuses_anything_but_exact_pins(tmp_path: Path) -> None:
    bad = tmp_path / "constraints.txt"
    bad.write_text("# -- runtime\nnumpy==2.4.6  # ok\n\nscipy>=1\n")
    with pytest.raises(ValueError, match="expected NAME==VERSION"):
        _tool().read_pins(bad)
    bad.write_text("numpy==2.4.6\n")
    with pytest.raises(ValueError, match="before the '# -- runtime' heading"):
        _tool().read_pins(bad)


def test_runtime_section_is_what_the_image_needs() -> None:
    """The Dockerfile installs the runtime section alone: it must hold the whole runtime
    closure (torch included) and nothing of the dev and bench extras."""
    tool = _tool()
    runtime = tool.read_sections()["runtime"]
    assert set(runtime) == set(tool.closure(()))
    assert "torch" in runtime and "pytest" not in runtime
