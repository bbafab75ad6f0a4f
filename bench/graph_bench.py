"""Benchmark the ChatStitch graph with the offline rules model.

1. One round after the first stitch: the wall time of ``graph.invoke`` for typical follow-up
   commands (target: under 0.5 s each).
2. The graph's overhead: the same tool calls made directly (the tools' functions on a scene, the
   patches merged, the final image composed) against the whole graph round (planning, routing,
   ToolNodes, checkpointing, the rules model itself). Target: under 10 %. The rules model's own
   reading of the commands (its ``_generate``, timed inside the same graph runs) is shown too,
   and the overhead without it: with a real LLM that time is the provider's.

    .venv/bin/python bench/graph_bench.py [--rounds 7] [--artifacts DIR] [--out bench/results/graph.md]

Prints a small table and writes it to ``--out``. Fair to both sides: each repetition runs the graph
and the direct calls in alternating order from the same scene with the same derived images removed,
after a ``gc.collect()`` (so a collection of earlier garbage does not land in one side's timing).
The overhead is taken from the best of the repetitions (the least disturbed by other jobs on a
shared machine), on wall time and on process CPU time; the medians are shown too. The first,
cold, repetition is not counted.

3. LangGraph's own floor for each round: a graph with the same state schema, checkpointer and
   durability whose nodes do nothing, run for as many steps as the round takes (each step a node
   and a conditional edge). What is left of the overhead above it is the agents' bookkeeping, the
   model calls and langchain's tool and model machinery.
"""

from __future__ import annotations

import argparse
import functools
import gc
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import NamedTuple

from timing import publish

DEFINE = (
    "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: "
    "mark it and box it"
)
ROUNDS = [
    (
        "define + mark + box + asset",
        DEFINE,
        [
            (
                "place_partner_gps",
                {
                    "partner_id": "7",
                    "lat": 39.95712,
                    "lon": 116.31071,
                    "heading_deg": 92,
                    "category": "suv",
                    "colour": "red",
                },
            ),
            ("measure_box", {"partner_id": "7", "length_m": 4.7, "width_m": 1.9, "height_m": 1.7}),
            ("choose_asset", {"partner_id": "7", "description": "red SUV"}),
        ],
    ),
    ("colour only", "make it blue", [("set_colour", {"partner_id": "7", "colour": "blue"})]),
    (
        "see-through (view + style + 3D render)",
        "show me car 5 through the building",
        [
            ("compute_view", {"partner_id": "5"}),
            ("set_render_style", {"partner_id": "5", "see_through": True}),
            ("render_partners", {"partner_id": "5"}),
        ],
    ),
    (
        "load 5 partners + box them",
        "load partners from samples/street/partners.json",
        [
            ("load_partners_file", {"file": "street-partners"}),
            *[("measure_box", {"partner_id": str(i)}) for i in range(1, 6)],
        ],
    ),
]


def _cold(artifacts: Path) -> None:
    """Forget the derived images (composites, render layers) so a round draws and renders again."""
    from chatstitch.tools import agent_render

    shutil.rmtree(artifacts / "composites", ignore_errors=True)
    agent_render._LAYERS.clear()  # noqa: SLF001 - the bench's own cache reset


class ModelClock:
    """Seconds the offline model spends reading (its own ``_generate``), summed over a run.

    With a real LLM the model's time is the provider's, not the graph's; the rules model's is
    shown apart so that the graph's own part can be read without it (langchain's chat-model
    interface around each call stays on the graph's side)."""

    def __init__(self) -> None:
        from chatstitch.graph.rules_model import RulesChatModel

        self.seconds = 0.0
        reading = RulesChatModel._generate  # noqa: SLF001 - timed, not changed

        @functools.wraps(reading)  # langchain reads its signature (``run_manager``)
        def timed(model, *args, **kwargs):
            start = time.perf_counter()
            try:
                return reading(model, *args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        RulesChatModel._generate = timed  # noqa: SLF001


class Timings:
    """Wall and process-CPU seconds of repeated runs of the graph and of the direct calls, and
    the offline model's own seconds in each graph run."""

    def __init__(self, clock: ModelClock) -> None:
        self.clock = clock
        self.graph: list[tuple[float, float]] = []
        self.direct: list[tuple[float, float]] = []
        self.model: list[float] = []

    def pair(
        self,
        index: int,
        graph: Callable[[], None],
        direct: Callable[[], None],
        *,
        keep: bool,
        before: Callable[[], None] = lambda: None,
    ) -> None:
        """Time both sides once (``before`` untimed ahead of each), in an order that alternates."""
        sides = [(graph, self.graph), (direct, self.direct)]
        for run, into in sides if index % 2 == 0 else sides[::-1]:
            before()
            gc.collect()
            wall, cpu, model = time.perf_counter(), time.process_time(), self.clock.seconds
            run()
            if keep:
                into.append((time.perf_counter() - wall, time.process_time() - cpu))
                if into is self.graph:
                    self.model.append(self.clock.seconds - model)

    def row(self, label: str) -> Row:
        g, d = min(t for t, _ in self.graph), min(t for t, _ in self.direct)
        g_cpu, d_cpu = min(c for _, c in self.graph), min(c for _, c in self.direct)
        g_own = min(t - m for (t, _), m in zip(self.graph, self.model, strict=True))
        return Row(
            label=label,
            graph=g,
            graph_median=statistics.median(t for t, _ in self.graph),
            direct=d,
            direct_median=statistics.median(t for t, _ in self.direct),
            wall=_percent(g, d),
            cpu=_percent(g_cpu, d_cpu),
            model=statistics.median(self.model),
            without_model=_percent(g_own, d),
        )


class Row(NamedTuple):
    """One round's result: best and median seconds, overheads in percent of the direct calls."""

    label: str
    graph: float
    graph_median: float
    direct: float
    direct_median: float
    wall: float
    cpu: float
    model: float
    without_model: float


def _percent(graph: float, direct: float) -> float:
    return (graph - direct) / direct * 100 if direct > 0 else float("nan")


def langgraph_floor(steps: int, repeat: int) -> float:
    """Best seconds of one turn of ``steps`` empty nodes with the graph's state, checkpointer and
    durability."""
    from langgraph.checkpoint.memory import InMemorySaver
    from langgraph.graph import END, START, StateGraph

    from chatstitch.graph.state import InputState, OutputState, State

    builder = StateGraph(State, input_schema=InputState, output_schema=OutputState)
    names = [f"step{i}" for i in range(steps)]
    for i, name in enumerate(names):
        builder.add_node(name, lambda state, i=i: {"attempts": i})
        after = names[i + 1] if i + 1 < steps else END
        builder.add_conditional_edges(name, lambda state, after=after: after, [after])
    builder.add_edge(START, names[0])
    graph = builder.compile(checkpointer=InMemorySaver())
    best = float("inf")
    for index in range(repeat + 1):
        config = {"configurable": {"thread_id": f"floor-{index}"}}
        # so a checkpoint is loaded; one checkpoint per turn, as build_graph's default durability
        graph.invoke({"messages": [("user", "a first turn")]}, config, durability="exit")
        gc.collect()
        start = time.perf_counter()
        graph.invoke({"messages": [("user", "the timed turn")]}, config, durability="exit")
        if index > 0:
            best = min(best, time.perf_counter() - start)
    return best


def _direct(graph_tools, env, scene, calls):
    """Run the tool functions directly on a scene, merge their patches, compose the image."""
    from chatstitch.graph.compose import compose
    from chatstitch.tools.agent_common import apply_patch

    for name, args in calls:
        if name not in graph_tools:  # e.g. render_partners without the renderer
            continue
        runtime = SimpleNamespace(state={"draft": scene}, context=env.default, stream_writer=None)
        _, payload = graph_tools[name].func(**args, runtime=runtime)
        scene = apply_patch(scene, payload["ops"])
    compose(env.store(None), scene, lambda: env.bank(None))
    return scene


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7, help="timed repetitions of each round")
    parser.add_argument(
        "--artifacts", type=Path, default=None, help="artifact folder (default: a temporary one)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).parent / "results" / "graph.md",
        help="where the table goes",
    )
    args = parser.parse_args(argv)

    from langgraph.checkpoint.memory import InMemorySaver

    from chatstitch.graph.context import Context
    from chatstitch.graph.graph import TOOL_MODULES, build_graph
    from chatstitch.tools.agent_common import Env

    artifacts = args.artifacts or Path(tempfile.mkdtemp(prefix="chatstitch-bench-"))
    context = Context(artifact_dir=artifacts)
    graph = build_graph("rules", checkpointer=InMemorySaver(), context=context)
    env = Env(default=context)
    tools = {t.name: t for module in TOOL_MODULES.values() for t in module.make_tools(env)}

    t0 = time.perf_counter()
    first = graph.invoke(
        {"messages": [("user", "Stitch the surround view from the sample street")]},
        {"configurable": {"thread_id": "warm"}},
    )
    stitch_s = time.perf_counter() - t0
    base_scene = first["scene"]

    def prepare(label: str, config: dict):
        """The thread a round starts from: the stitched scene (+ car 7, or the sample partners)."""
        graph.invoke({"messages": [("user", "Stitch the surround view from the sample street")]}, config)
        if label.startswith("see-through"):
            graph.invoke({"messages": [("user", "load the sample partners")]}, config)
        elif label != ROUNDS[0][0] and "load" not in label:
            graph.invoke({"messages": [("user", DEFINE)]}, config)
        else:
            return base_scene
        return graph.get_state(config).values["scene"]

    clock = ModelClock()
    rows, floors = [], {}
    for label, command, calls in ROUNDS:
        counting = {"configurable": {"thread_id": f"{label}-steps"}}
        prepare(label, counting)
        updates = graph.stream({"messages": [("user", command)]}, counting, stream_mode="updates")
        steps = sum(1 for _ in updates)  # one update per node run
        timings = Timings(clock)
        for index in range(args.rounds + 1):
            config = {"configurable": {"thread_id": f"{label}-{index}"}}
            start_scene = prepare(label, config)

            def run_graph(config=config, label=label, command=command) -> None:
                out = graph.invoke({"messages": [("user", command)]}, config)
                if out["turn"].error:
                    raise SystemExit(f"{label}: the round failed: {out['turn'].error}")

            def run_direct(scene=start_scene, calls=calls) -> None:
                _direct(tools, env, scene, calls)

            # the first repetition is cold (imports, caches): not kept
            timings.pair(index, run_graph, run_direct, keep=index > 0, before=lambda: _cold(artifacts))
        rows.append(timings.row(label))
        floors[label] = (steps, langgraph_floor(steps, args.rounds))

    # a round whose tools do real work: stitching into an empty store (no cached panorama)
    timings = Timings(clock)
    for index in range(min(6, args.rounds)):  # an even count: each order as often
        fresh = Context(artifact_dir=Path(tempfile.mkdtemp(prefix="chatstitch-bench-cold-")))

        def stitch_graph(index=index, fresh=fresh) -> None:
            out = graph.invoke(
                {"messages": [("user", "Stitch the surround view from the sample street")]},
                {"configurable": {"thread_id": f"cold-{index}"}},
                context=fresh,
            )
            assert out["turn"].error is None, out["turn"].error

        cold_env = Env(default=Context(artifact_dir=Path(tempfile.mkdtemp(prefix="chatstitch-bench-cold-"))))
        cold_tools = {t.name: t for module in TOOL_MODULES.values() for t in module.make_tools(cold_env)}

        def stitch_direct(cold_env=cold_env, cold_tools=cold_tools) -> None:
            _direct(
                cold_tools,
                cold_env,
                base_scene.model_copy(update={"panorama_key": None}),
                [("stitch_surround_view", {"rig": "street"})],
            )

        timings.pair(index, stitch_graph, stitch_direct, keep=True)
    rows.append(timings.row("stitch into an empty store"))

    lines = [
        f"best (median) of {args.rounds} rounds each, graph and direct calls in alternating order; "
        "rules model; InMemorySaver; overhead from the best times",
        "",
        "| round | graph.invoke (s) | same tools directly (s) | graph overhead, wall | graph overhead, CPU "
        "| the rules model's own reading (median) | graph overhead without it, wall "
        "| LangGraph's floor: the same steps, empty |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        floor = "-"
        if row.label in floors:
            steps, seconds = floors[row.label]
            share = _percent(row.direct + seconds, row.direct)
            floor = f"{steps} steps: {seconds * 1000:.1f} ms ({share:+.0f} %)"
        lines.append(
            f"| {row.label} | {row.graph:.3f} ({row.graph_median:.3f}) | "
            f"{row.direct:.3f} ({row.direct_median:.3f}) | "
            f"{row.wall:+.0f} % ({(row.graph - row.direct) * 1000:.0f} ms) | {row.cpu:+.0f} % | "
            f"{row.model * 1000:.1f} ms | {row.without_model:+.0f} % | {floor} |"
        )
    follow_ups = [row for row in rows if not row.label.startswith("stitch")]
    worst = max(row.graph for row in follow_ups)
    light = max(row.wall for row in follow_ups)
    light_own = max(row.without_model for row in follow_ups)
    stitch_overhead = rows[-1].wall
    lines += [
        "",
        f"slowest follow-up round {worst:.3f} s (target < 0.5 s): {'OK' if worst < 0.5 else 'MISSED'}",
        f"graph overhead (target < 10 %): at most {light:+.1f} % on the follow-up rounds, "
        f"{stitch_overhead:+.1f} % on the stitch: {'OK' if max(light, stitch_overhead) < 10 else 'MISSED'}; "
        f"without the rules model's own reading at most {light_own:+.1f} % on the follow-up rounds",
    ]
    print(f"first stitch of the sample (cold, incl. imports of the tools): {stitch_s:.2f} s")
    print(f"artifacts in {artifacts}\n")
    publish(lines, args.out)


if __name__ == "__main__":
    main()
