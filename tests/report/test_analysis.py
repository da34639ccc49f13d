"""soarbench.report.analysis: what the report reads off the records."""


def test_a_registered_plug_in_thermal_is_a_thermal_to_the_report(monkeypatch):
    """The report finds thermals by type (Thermal), not by a closed list of kinds."""
    import soarbench.atmosphere.registry as registry
    from soarbench.atmosphere import BellThermal, DrydenTurbulence
    from soarbench.report import analysis as an

    class PlugInThermal(BellThermal):
        kind = "plug_in_thermal"

    known = {"plug_in_thermal": PlugInThermal, "dryden": DrydenTurbulence}
    monkeypatch.setattr(registry, "component_class", lambda kind: known[kind])
    an.is_thermal_kind.cache_clear()
    try:
        scenario = {"air": [{"kind": "dryden"}, {"kind": "plug_in_thermal", "x": 5.0}, {"kind": "no_such_kind"}]}
        assert an.first_thermal(scenario) == {"kind": "plug_in_thermal", "x": 5.0}
        assert not an.is_thermal_kind("no_such_kind") and not an.is_thermal_kind("dryden")
    finally:
        an.is_thermal_kind.cache_clear()


def test_score_roles_come_from_the_plug_ins_that_declare_them(monkeypatch):
    """E_ref, E_opt and the reference records are declared through soarbench.score_roles."""
    import importlib.metadata

    from soarbench.report import analysis as an
    from tests.optimal.test_cli_optimal import record

    declared = importlib.metadata.entry_points(group=an.SCORE_ROLES_GROUP)
    assert {ep.name: ep.value for ep in declared} == {
        "E_ref": "soarbench.baselines.fixed_attitude:WingsLevel", "E_opt": "soarbench.optimal.references:INTERFACE",
        "references": "soarbench.optimal.references:REFERENCES"}
    assert (an.REFERENCE_CONTROLLER, an.OPTIMAL_CONTROLLER) == ("wings-level", "optimal-interface")

    class Declared:  # another plug-in's roles: its own trivial glide and ceiling
        def __init__(self, name, value):
            self.name, self.value, self._value = name, f"x:{name}", value

        def load(self):
            return self._value

    roles = [Declared("E_ref", "my-glide"), Declared("E_opt", "my-ceiling"), Declared("references", ("my-ceiling",))]
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: roles)
    an.score_roles.cache_clear()
    try:
        scores = an.normalised_scores([record("my-glide", 0.0), record("my-ceiling", 1000.0, True),
                                       record("good", 250.0)])
        assert scores.scores == {0: 0.0, 1: 1.0, 2: 0.25}
        assert an.is_reference("my-ceiling") and not an.is_reference("optimal-interface")
    finally:
        an.score_roles.cache_clear()
