"""The entry-point scan is kept per import path (soarbench/plugins.py): a plug-in whose folder joins
``sys.path`` is found at once, and one whose folder leaves it is gone."""

from soarbench.controllers import ENTRY_POINT_GROUP, available_controllers
from tests.plugin_site import install_plugin


def test_a_plugin_folder_put_on_the_path_is_scanned_afresh(tmp_path, monkeypatch):
    site = tmp_path / "site"
    install_plugin(site, "my_gliders", ENTRY_POINT_GROUP, {"my-glider": "my_gliders:Glider"})
    before = available_controllers()
    assert "my-glider" not in before
    monkeypatch.syspath_prepend(str(site))
    after = available_controllers()
    assert after["my-glider"] == "my_gliders:Glider"
    assert {name: target for name, target in after.items() if name != "my-glider"} == before
    monkeypatch.undo()
    assert "my-glider" not in available_controllers()

