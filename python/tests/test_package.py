"""The package itself: what `import qsac` brings in (and what it must not), registration."""

import subprocess
import sys

import gymnasium as gym
import qsac


def test_import_qsac_needs_no_torch():
    code = (
        "import sys, qsac, qsac.envs; "
        "assert 'torch' not in sys.modules, 'import qsac pulled in torch'; "
        "assert 'qsac/RoboticArm-v0' in __import__('gymnasium').registry"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_public_names():
    for name in [
        "Circuit",
        "IkPolicy",
        "ik_benchmark",
        "episode_seed",
        "envs",
        "DEFAULT_C1",
        "DEFAULT_C2",
    ]:
        assert hasattr(qsac, name), name
    assert qsac.__version__.count(".") == 2
    assert (qsac.DEFAULT_C1, qsac.DEFAULT_C2) == (1.0, 4.0)
    assert qsac.envs.ENV_ID in gym.registry
    assert gym.spec(qsac.envs.ENV_ID).vector_entry_point is not None
    assert repr(qsac.IkPolicy()) == "IkPolicy(c1=1, c2=4)"


def _public(module):
    names = getattr(module, "__all__", None) or [n for n in vars(module) if not n.startswith("_")]
    return [(f"{module.__name__}.{n}", getattr(module, n)) for n in names]


def test_every_public_class_and_function_has_a_docstring():
    import inspect

    import qsac.builder
    import qsac.envs

    modules = [qsac, qsac.envs, qsac.builder]
    try:
        import qsac.torch

        modules.append(qsac.torch)
    except ImportError:  # torch missing: its module is checked where torch is installed
        pass
    missing = []
    for module in modules:
        for name, obj in _public(module):
            if inspect.ismodule(obj) or not callable(obj):
                continue
            if not (obj.__doc__ or "").strip():
                missing.append(name)
            if not inspect.isclass(obj):
                continue
            for attr, member in vars(obj).items():
                if attr.startswith("_") or not (callable(member) or hasattr(member, "__get__")):
                    continue
                doc = getattr(member, "__doc__", None)
                if isinstance(member, (staticmethod, classmethod)):
                    doc = member.__func__.__doc__
                if not (doc or "").strip():
                    missing.append(f"{name}.{attr}")
    assert not missing, f"no docstring: {missing}"
