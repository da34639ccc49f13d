"""The paper's fixed-attitude agent is tuned per scenario [P]: the tuned variant plays its role when present."""

from soarbench.report import paper
from tests.optimal.test_cli_optimal import record


def test_tuned_fixed_attitude_plays_the_paper_role_when_present():
    untuned = [record("td3", 1.0), record("fixed-attitude", 0.0)]
    assert paper.default_roles(untuned)[paper.FIXED] == "fixed-attitude"
    assert paper.default_roles([*untuned, record("fixed-attitude-tuned", 0.5)])[paper.FIXED] == "fixed-attitude-tuned"
    assert paper.default_roles(untuned)[paper.TD3] == "td3"
