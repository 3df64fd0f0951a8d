"""The package's surface as help() and IDEs show it: `__all__` in every module, a docstring on every public
callable (methods included), real defaults in the signatures, names as imported. The stubs themselves are
checked by mypy's stubtest in run-tests.sh."""

import importlib
import inspect

import pytest

MODULES = ["focusdrive", "focusdrive.pdm", "focusdrive.metrics", "focusdrive.format", "focusdrive.navsim"]


def public(module):
    for name in module.__all__:
        obj = getattr(module, name)
        yield f"{module.__name__}.{name}", obj
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if (not attr.startswith("_") or attr in ("__call__", "__len__")) and callable(member):
                    yield f"{module.__name__}.{name}.{attr}", member
                elif isinstance(member, property) or type(member).__name__ == "getset_descriptor":
                    yield f"{module.__name__}.{name}.{attr}", member


@pytest.mark.parametrize("name", MODULES)
def test_every_module_has_all_and_a_docstring_on_every_public_callable(name):
    module = importlib.import_module(name)
    assert module.__doc__ and isinstance(module.__all__, list) and module.__all__
    missing = [what for what, obj in public(module) if (callable(obj) or isinstance(obj, property))
               and not (getattr(obj, "__doc__", None) or "").strip()]
    assert not missing, f"no docstring: {missing}"


def test_signatures_show_the_real_defaults():
    from focusdrive import metrics, pdm
    from focusdrive.navsim import PdmReward

    def defaults(f):
        return {k: p.default for k, p in inspect.signature(f).parameters.items() if p.default is not p.empty}

    assert defaults(metrics.read_map) == {"size": (256, 256)}
    assert defaults(metrics.evaluate_dirs) == {"groups": None, "seed": 0, "size": (256, 256), "variant": "benchmark",
                                               "allow_missing": False}
    assert defaults(metrics.auc_b) == {"seed": 0, "splits": 100, "variant": "benchmark"}
    assert defaults(pdm.Scorer) == {"version": "v2", "human_filter": True, "pre_151": False}
    assert defaults(pdm.Scorer.score) == {"interval": 0.5, "horizon": 4.0, "details": False}
    assert defaults(pdm.Scorer.score_batch) == {"interval": 0.5, "horizon": 4.0}
    assert defaults(pdm.Scorer.rewards) == {"column": None, "failure": 0.0, "interval": 0.5, "horizon": 4.0}
    assert defaults(PdmReward)["interval"] == 0.5 and defaults(PdmReward)["horizon"] == 4.0
    assert pdm.read_trajectories.__name__ == "read_trajectories"
