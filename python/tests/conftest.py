import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def runner():
    """The `runner` binary (`$PANDA_RL_RUNNER`, else target/release/runner)."""
    path = pathlib.Path(os.environ.get("PANDA_RL_RUNNER", REPO / "target/release/runner"))
    if not path.is_file():
        pytest.fail(f"{path} is missing: run `cargo build --release` first")
    return path
