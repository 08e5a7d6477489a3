"""Selects the CPU Mitsuba variant before any test module imports drjit-using code; shared fixtures."""

import pytest

from radiance import backend

backend.use_variant("cpu")

from radiance.cli import main  # noqa: E402  (after the variant is chosen)

SYNTH = ["--views", "8", "--test-views", "2", "--res", "32", "--spp", "16", "--seed", "3"]


@pytest.fixture(scope="session")
def data(tmp_path_factory):
    """A tiny synth dataset of the table scene: 8 + 2 views at 32x32."""
    out = tmp_path_factory.mktemp("fit") / "table"
    assert main(["synth", "table", str(out), *SYNTH]) == 0
    return out


@pytest.fixture(scope="session")
def run(data, tmp_path_factory):
    """A 6-epoch tiny-preset fit of ``data`` (tests read it; those that change a run copy it first)."""
    out = tmp_path_factory.mktemp("fit") / "run"
    assert main(["fit", str(data), "--out", str(out), "--preset", "tiny", "--no-progress"]) == 0
    return out
