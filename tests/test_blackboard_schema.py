"""The blackboard schema table says who writes and reads each key, truly: checked
against every behaviour's declared READS and WRITES, and the Rerun log's reads."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from collections import defaultdict
from pathlib import Path

from navexec import behaviours
from navexec.behaviours.base import NavBehaviour
from navexec.behaviours.blackboard import KEYS

#: Readers outside the tree that the table may name.
OUTSIDE = {"rerun", "summary"}


def _names(text: str) -> set[str]:
    return {t.strip() for t in text.split(",") if t.strip()}


def _declared() -> tuple[dict[str, set[str]], dict[str, set[str]], list[type]]:
    """Per key, the behaviours modules whose classes write and read it."""
    writes: dict[str, set[str]] = defaultdict(set)
    reads: dict[str, set[str]] = defaultdict(set)
    classes = []
    for info in pkgutil.iter_modules(behaviours.__path__):
        mod = importlib.import_module(f"navexec.behaviours.{info.name}")
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if issubclass(cls, NavBehaviour) and cls.__module__ == mod.__name__:
                classes.append(cls)
                for key in cls.WRITES:
                    writes[key].add(info.name)
                for key in cls.READS:
                    reads[key].add(info.name)
    return writes, reads, classes


def test_the_schema_names_exactly_the_modules_that_declare_each_key():
    writes, reads, classes = _declared()
    assert len(classes) > 20  # the walk found the behaviours
    problems = []
    for key in sorted(set(writes) | set(reads) - set(KEYS)):
        if key not in KEYS:
            problems.append(f"{key}: declared by a behaviour, not in the schema")
    for key, (_type, writers, readers, _meaning) in KEYS.items():
        if _names(writers) != writes[key]:
            problems.append(f"{key}: the schema's writers {sorted(_names(writers))}, declared "
                            f"by {sorted(writes[key])}")
        inside = _names(readers) - OUTSIDE
        if inside != reads[key]:
            problems.append(f"{key}: the schema's readers {sorted(inside)}, declared by "
                            f"{sorted(reads[key])}")
        if not writes[key]:
            problems.append(f"{key}: nothing writes it")
    assert not problems, "\n".join(problems)


def test_the_rerun_log_reads_what_the_schema_says_it_does():
    source = Path(importlib.import_module("navexec.executive.rerun_log").__file__).read_text()
    read = set(re.findall(r'_bb\("([a-z_]+)"\)', source))
    named = {k for k, v in KEYS.items() if "rerun" in _names(v[2])}
    assert read == named, (sorted(read - named), sorted(named - read))


def test_every_behaviour_documents_its_keys():
    """Each behaviour's docstring has a Blackboard Variables section naming its keys
    (its own, or its base class's for the recovery leaves)."""
    _, _, classes = _declared()
    for cls in classes:
        if not (cls.READS or cls.WRITES):
            continue
        doc = next((inspect.getdoc(c) for c in cls.__mro__
                    if c.__dict__.get("__doc__") and "Blackboard Variables" in c.__doc__), None)
        assert doc is not None, f"{cls.__name__} has no Blackboard Variables section"
        section = doc[doc.index("Blackboard Variables"):]
        missing = [k for k in (*cls.READS, *cls.WRITES) if f"``{k}``" not in section]
        assert not missing, f"{cls.__name__}'s docstring does not name {missing}"


def test_declared_keys_read_and_write_as_through_the_client_and_others_are_refused():
    import py_trees
    import pytest
    from py_trees.blackboard import Blackboard

    class Probe(NavBehaviour):
        READS = ("pose",)
        WRITES = ("cmd_vel",)

        def update(self):  # pragma: no cover - never ticked
            return py_trees.common.Status.SUCCESS

    Blackboard.clear()
    b = Probe("probe")
    assert b.get("pose", "none") == "none"  # not written yet: the default
    b.set("cmd_vel", (0.1, 0.0))
    assert b.bb.get("cmd_vel") == (0.1, 0.0) and Blackboard.storage["/cmd_vel"] == (0.1, 0.0)
    Blackboard.storage["/pose"] = "estimate"
    assert b.get("pose") == "estimate"
    with pytest.raises(AttributeError):
        b.get("safety")  # not declared: the client refuses it
    with pytest.raises(AttributeError):
        b.set("pose", 1)  # read-only
    Blackboard.enable_activity_stream()
    stream = Blackboard.activity_stream
    try:
        b.get("pose")
        b.set("cmd_vel", (0.0, 0.0))
        kinds = [item.activity_type for item in stream.data]
        assert "READ" in kinds and "WRITE" in kinds  # the stream still sees both
    finally:
        Blackboard.disable_activity_stream()
        Blackboard.clear()
