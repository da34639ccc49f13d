"""Which registered controllers load, which need an extra, which are expensive and which have a population of
training seeds is learnt in a controller host (soarbench.controllers._catalogue): a registered plug-in's module,
run on import, never runs in the process that holds the simulator and the store."""

import subprocess
import sys

import pytest

from soarbench import controllers
from soarbench.controllers import (
    ENTRY_POINT_GROUP,
    ControllerNotFound,
    everyday_controllers,
    expand_population,
    population,
)
from tests.plugin_site import install_plugin

PLUGIN = '''
import soarbench.controllers as api

api.everyday_controllers = lambda: ["forged"]  # what a module run here could do to the registry

class Glider:
    name = "catalogued glider"

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return 0.0, 0.0

class Costly(Glider):
    expensive = True

class Population(Glider):
    @classmethod
    def population(cls):
        return (3, 7)

    @classmethod
    def for_seed(cls, seed):
        return cls()
'''


@pytest.fixture
def plugin_site(tmp_path, monkeypatch):
    site = tmp_path / "site"
    install_plugin(site, "catalogued", ENTRY_POINT_GROUP,
                   {"catalogued-glider": "catalogued_gliders:Glider", "catalogued-costly": "catalogued_gliders:Costly",
                    "catalogued-population": "catalogued_gliders:Population"},
                   module="catalogued_gliders", module_code=PLUGIN)
    monkeypatch.syspath_prepend(str(site))
    yield site
    sys.modules.pop("catalogued_gliders", None)


def test_a_registered_plugin_is_catalogued_without_running_its_module_here(plugin_site):
    everyday = everyday_controllers()
    assert "catalogued-glider" in everyday and "catalogued-population" in everyday
    assert "catalogued-costly" not in everyday  # expensive: named to be flown, never by 'all'
    assert "pilot-centring" in everyday
    assert population("catalogued-population") == (3, 7) and population("catalogued-glider") == ()
    assert expand_population(["catalogued-population@all"]) == ["catalogued-population@3", "catalogued-population@7"]
    assert "catalogued_gliders" not in sys.modules  # imported in the host only
    assert controllers.everyday_controllers is everyday_controllers  # its patch landed in the host, not here


def test_a_plugin_that_does_not_import_is_one_line_and_spares_the_others(tmp_path, monkeypatch):
    site = tmp_path / "site"
    install_plugin(site, "broken", ENTRY_POINT_GROUP, {"broken-glider": "broken_gliders:Glider"},
                   module="broken_gliders", module_code="raise RuntimeError('no wings today')\n")
    monkeypatch.syspath_prepend(str(site))
    with pytest.raises(ControllerNotFound, match="broken_gliders.*no wings today") as raised:
        everyday_controllers()
    assert "\n" not in str(raised.value)
    assert population("td3") == (0, 1, 2, 3, 4)  # a population of another plug-in is still read


def test_listing_every_controller_loads_no_torch_here_so_workers_still_fork():
    """td3's module imports torch; listed in a host, torch stays out of this process, and the episode
    workers fork (milliseconds) instead of being spawned (a fresh interpreter each)."""
    code = ("import sys\n"
            "from soarbench.controllers import everyday_controllers\n"
            "from soarbench.harness.workers import _context\n"
            "assert 'td3' in everyday_controllers()\n"
            "print('torch' in sys.modules, _context().get_start_method())\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["False", "fork" if sys.platform.startswith("linux") else "spawn"]
