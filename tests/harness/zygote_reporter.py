"""A controller that reports, in its command, what its interpreter had imported before it was built
(tests/harness/test_zygote.py): pitch 1 if torch, roll 1 if an earlier controller's module marked it."""

import builtins
import sys


class Reports:
    name = "reports its interpreter"

    def __init__(self):
        self.torch = "torch" in sys.modules
        self.marked = hasattr(builtins, "_soarbench_zygote_mark")

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return float(self.torch), float(self.marked)


class OpenFiles:
    """Its command: the number of file descriptors open in its interpreter when it was built, and 0."""

    name = "reports its open files"

    def __init__(self):
        import os

        self.open = len(os.listdir("/proc/self/fd"))

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return float(self.open), 0.0
