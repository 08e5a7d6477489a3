"""A table run sharp enough for silhouettes to mean something (the shared 32-pixel tiny fit is too soft:
its meshes reach an IoU of about 0.8 with its own opacity at best), fitted once for tests/export."""

import pytest

from radiance.cli import main

SYNTH = ["--views", "16", "--test-views", "2", "--res", "48", "--spp", "16", "--seed", "3"]
FIT = ["--preset", "tiny", "--grid-res", "48", "--batch-rays", "2048", "--epochs", "6", "--entropy", "0.1", "--distortion", "0.01",
       "--no-progress"]


@pytest.fixture(scope="session")
def capture(tmp_path_factory):
    """A 48-pixel table dataset, 16 + 2 views, alone in CAPTURE/table: camera files written into CAPTURE
    name its images from inside, so they load back through radiance.data."""
    out = tmp_path_factory.mktemp("capture") / "table"
    assert main(["synth", "table", str(out), *SYNTH]) == 0
    return out


@pytest.fixture(scope="session")
def table_run(capture, tmp_path_factory):
    """A 6-epoch fit of ``capture`` (tests read it, never change it)."""
    out = tmp_path_factory.mktemp("export") / "run"
    assert main(["fit", str(capture), "--out", str(out), *FIT]) == 0
    return out
