"""Benchmark the ChatStitch graph with the offline rules model.

1. One round after the first stitch: the wall time of ``graph.invoke`` for typical follow-up
   commands (target: under 0.5 s each).
2. The graph's overhead: the same tool calls made directly (the tools' functions on a scene, the
   patches merged, the final image composed) against the whole graph round (planning, routing,
   ToolNodes, checkpointing, the rules model itself). Target: under 10 %.

    .venv/bin/python bench/graph_bench.py [--rounds 7] [--artifacts DIR]

Prints a small table (median of the rounds; the first, cold, round is not counted).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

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
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--artifacts", type=Path, default=None)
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

    rows = []
    for label, command, calls in ROUNDS:
        graph_times, direct_times = [], []
        for index in range(args.rounds + 1):
            config = {"configurable": {"thread_id": f"{label}-{index}"}}
            # each round starts from the stitched scene (+ car 7 for the follow-ups)
            graph.invoke({"messages": [("user", "Stitch the surround view from the sample street")]}, config)
            start_scene = base_scene
            if label.startswith("see-through"):
                graph.invoke({"messages": [("user", "load the sample partners")]}, config)
                start_scene = graph.get_state(config).values["scene"]
            elif label != ROUNDS[0][0] and "load" not in label:
                graph.invoke({"messages": [("user", DEFINE)]}, config)
                start_scene = graph.get_state(config).values["scene"]
            _cold(artifacts)
            t = time.perf_counter()
            out = graph.invoke({"messages": [("user", command)]}, config)
            elapsed = time.perf_counter() - t
            if out["turn"].error:
                raise SystemExit(f"{label}: the round failed: {out['turn'].error}")
            _cold(artifacts)
            t = time.perf_counter()
            _direct(tools, env, start_scene, calls)
            direct = time.perf_counter() - t
            if index:  # the first round is cold (imports, caches)
                graph_times.append(elapsed)
                direct_times.append(direct)
        g, d = statistics.median(graph_times), statistics.median(direct_times)
        rows.append((label, g, d, (g - d) / d * 100 if d > 0 else float("nan")))

    # a round whose tools do real work: stitching into an empty store (no cached panorama)
    graph_times, direct_times = [], []
    for index in range(min(3, args.rounds)):
        fresh = Context(artifact_dir=Path(tempfile.mkdtemp(prefix="chatstitch-bench-cold-")))
        t = time.perf_counter()
        out = graph.invoke(
            {"messages": [("user", "Stitch the surround view from the sample street")]},
            {"configurable": {"thread_id": f"cold-{index}"}},
            context=fresh,
        )
        graph_times.append(time.perf_counter() - t)
        assert out["turn"].error is None, out["turn"].error
        cold_env = Env(default=fresh)
        cold_tools = {t.name: t for module in TOOL_MODULES.values() for t in module.make_tools(cold_env)}
        fresh_dir = Context(artifact_dir=Path(tempfile.mkdtemp(prefix="chatstitch-bench-cold-")))
        cold_env.default = fresh_dir
        t = time.perf_counter()
        _direct(
            cold_tools,
            cold_env,
            base_scene.model_copy(update={"panorama_key": None}),
            [("stitch_surround_view", {"rig": "street"})],
        )
        direct_times.append(time.perf_counter() - t)
    g, d = statistics.median(graph_times), statistics.median(direct_times)
    rows.append(("stitch into an empty store", g, d, (g - d) / d * 100))

    print(f"first stitch of the sample (cold, incl. imports of the tools): {stitch_s:.2f} s")
    print(f"median of {args.rounds} rounds each; rules model; InMemorySaver; artifacts in {artifacts}\n")
    print("| round | graph.invoke (s) | same tools directly (s) | graph overhead |")
    print("|---|---:|---:|---:|")
    for label, g, d, overhead in rows:
        print(f"| {label} | {g:.3f} | {d:.3f} | {overhead:+.0f} % ({(g - d) * 1000:.0f} ms) |")
    worst = max(g for label, g, _, _ in rows if not label.startswith("stitch"))
    print(f"\nslowest follow-up round {worst:.3f} s (target < 0.5 s): {'OK' if worst < 0.5 else 'MISSED'}")
    stitch_overhead = rows[-1][3]
    print(
        f"graph overhead on a round whose tools do real work (the stitch): {stitch_overhead:+.1f} % "
        f"(target < 10 %): {'OK' if stitch_overhead < 10 else 'MISSED'}; on the light rounds the "
        "overhead is the fixed cost of planning, routing and checkpointing (see the ms column)"
    )


if __name__ == "__main__":
    main()
