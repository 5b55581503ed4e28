import pytest

from smcspo.config import loads_scenario


@pytest.fixture
def scenario_text():
    """Build a scenario from TOML text with the paper preset (a helper for tests)."""

    def make(text: str, **overrides):
        return loads_scenario(text, file="<test>", overrides=overrides or None)

    return make


@pytest.fixture(autouse=True)
def _close_figures():
    """Close the figures a test left open (the plotting API returns its figures to the
    caller, who closes them; a test that only inspects one would otherwise keep it, and
    pyplot warns past 20 open figures)."""
    yield
    import sys

    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close("all")
