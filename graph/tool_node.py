"""``SerialToolNode``: the ``ToolNode`` each specialist runs its tool calls through, in its own step."""

from __future__ import annotations

from typing import Any

from langchain_core.messages import ToolMessage
from langchain_core.runnables import RunnableConfig
from langchain_core.runnables.config import get_config_list
from langgraph.prebuilt import ToolNode, ToolRuntime
from langgraph.runtime import Runtime


class SerialToolNode(ToolNode):
    """A ``ToolNode`` that runs a step's tool calls one after another in the caller's own thread.

    ``ToolNode`` starts a fresh thread pool for every step. These tools are CPU-bound (NumPy and
    OpenCV under the GIL; rendering is behind one lock), so the threads add no parallelism, only a
    thread start and a hand-off per step (milliseconds on a busy 2-core machine) and, with several
    calls in a step, GIL contention. Each call still goes through ToolNode's own ``_run_one``
    (argument validation, injected runtime, error handling), and the results keep the call order.

    A specialist calls :meth:`results` from its own node, so that its model's answer, the tool
    calls and their application are one graph step (every step costs LangGraph's bookkeeping); as a
    node of its own it returns the results on its ``messages_key``.
    """

    def results(self, input: dict, config: RunnableConfig, runtime: Runtime) -> list[ToolMessage]:
        """The results of the tool calls of the last AI message in ``input[messages_key]``, in order."""
        tool_calls, input_type = self._parse_input(input)
        outputs = []
        for call, cfg in zip(tool_calls, get_config_list(config, len(tool_calls)), strict=True):
            tool_runtime = ToolRuntime(
                state=self._extract_state(input, cfg),
                tool_call_id=call["id"],
                config=cfg,
                context=runtime.context,
                store=runtime.store,
                stream_writer=runtime.stream_writer,
                tools=list(self.tools_by_name.values()),
                execution_info=runtime.execution_info,
                server_info=runtime.server_info,
            )
            outputs.append(self._run_one(call, input_type, tool_runtime))
        return self._combine_tool_outputs(outputs, input_type)[self._messages_key]

    def _func(self, input: Any, config: RunnableConfig, runtime: Runtime) -> Any:
        return {self._messages_key: self.results(input, config, runtime)}
