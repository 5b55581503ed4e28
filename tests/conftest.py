import pytest

from smcspo.config import loads_scenario


@pytest.fixture
def scenario_text():
    """Build a scenario from TOML text with the paper preset (a helper for tests)."""

    def make(text: str, **overrides):
        return loads_scenario(text, file="<test>", overrides=overrides or None)

    return make
