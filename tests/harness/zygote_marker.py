"""A controller whose module marks the interpreter it is imported in (tests/harness/test_zygote.py)."""

import builtins

builtins._soarbench_zygote_mark = True  # type: ignore[attr-defined]


class Marks:
    name = "marks its interpreter"

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return 0.0, 0.0
