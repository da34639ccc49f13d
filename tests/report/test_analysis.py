"""soarbench.report.analysis: what the report reads off the records."""


def test_a_registered_plug_in_thermal_is_a_thermal_to_the_report(monkeypatch):
    """The report finds thermals by type (Thermal), not by a closed list of kinds (issue 10)."""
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
