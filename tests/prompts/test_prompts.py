"""The specialists' few-shot examples: each is a call its tool accepts, and the one the offline model
makes for the same instruction (so the prompt a real LLM reads and the rules model agree)."""

from __future__ import annotations

import json
import re
from importlib import resources

import pytest

from chatstitch.graph.context import Context
from chatstitch.graph.graph import TOOL_MODULES
from chatstitch.graph.rules_model import specialist_call
from chatstitch.tools.agent_common import Env

EXAMPLE_RE = re.compile(r"^Instruction: (?P<instruction>.+)\n-> (?P<tool>\w+)\((?P<args>.*)\)$", re.M)
ARGUMENT_RE = re.compile(r'(\w+):\s*("(?:[^"\\]|\\.)*"|[-+\w.]+)')
FILES = [{"id": "street", "kind": "rig"}, {"id": "street-partners", "kind": "partners"}]


def _examples() -> list[tuple[str, str, str, dict]]:
    out = []
    for agent in TOOL_MODULES:
        text = (resources.files("chatstitch.prompts") / f"{agent}.md").read_text(encoding="utf-8")
        for found in EXAMPLE_RE.finditer(text):
            args = {key: json.loads(value) for key, value in ARGUMENT_RE.findall(found.group("args"))}
            out.append((agent, found.group("instruction"), found.group("tool"), args))
    return out


EXAMPLES = _examples()


def test_every_specialist_prompt_has_examples():
    assert {agent for agent, *_ in EXAMPLES} == set(TOOL_MODULES)


@pytest.mark.parametrize(
    ("agent", "instruction", "tool", "args"), EXAMPLES, ids=[e[1][:50] for e in EXAMPLES]
)
def test_a_prompt_example_is_a_valid_call_and_the_offline_model_makes_it(agent, instruction, tool, args):
    tools = {t.name: t for t in TOOL_MODULES[agent].make_tools(Env(default=Context()))}
    assert tool in tools, f"{agent}'s prompt names {tool!r}; its tools: {sorted(tools)}"
    tools[tool].args_schema.model_validate(args)
    assert specialist_call(agent, instruction, {"files": FILES}) == (tool, args)
